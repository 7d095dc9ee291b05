"""Adaptive BFS-ESTIMATE: sample more where the current candidate's values depend on M̃.

Alg. 5 spends the same K on every (state, joint action). Most pairs hardly matter for a given
candidate π ⋈ τ: the values VERIFYNASH compares (Ĵ_j, dev_j), and the certificate ε̄
(``marl_spec.certificate``), depend on a pair in proportion to how often the processes they are the
values of play it, times how loose its estimate is. The rule, the same for every game:

1. BFS-ESTIMATE with ``base`` samples per pair (every state, every joint action), the first tenth
   of each pair's draws fixing its cells and the rest held out (``bfs_estimate(split=…)``).
2. Propose the best candidate on M̃, verify it (Alg. 6), build π ⋈ τ (PUNSTRAT) and certify it
   (with ``"verify"``, in the last round only: its rounds need no ε̄ to place their samples).
3. Stop when ε̄ ≤ ε (PAC-certified) or the budget is spent. The budget depends on what the run
   samples for (``SearchConfig.sample_budget``):

   - ``"certify"`` (the default): ``budget_factor`` × the first BFS-ESTIMATE's samples, in
     ``max_rounds`` rounds. When, from round ``judge_after`` on, even the whole remaining budget is
     forecast (``plan_refinements``) to leave the candidate's ε̄ > ``give_up`` · ε, the budget
     shrinks to the "verify" one: a game that cannot be certified at a practical budget does not
     spend one. A candidate is judged so only after a round has refined the model for it (a new
     one, planned on a model refined for another, is not yet where its values are known).
   - ``"verify"`` (the cheap mode): ``estimate_factor`` × the first BFS-ESTIMATE's samples, in
     ``verify_rounds`` rounds. Enough for Alg. 6 to judge the candidate on a model that is good
     where the candidate's values depend on it; ε̄ is computed and reported, and it certifies
     where that happens to be cheap.
   - a number N: at most N estimation samples in all (at least the first BFS-ESTIMATE), in
     ``max_rounds`` rounds.
4. Otherwise refine pairs, each ×``growth``, within this round's share of the budget (what is left
   over the rounds left; when sampling for ε̄, at most ``round_growth`` × the samples drawn so far). A refined
   pair's earlier draws fix its new cells and the new draws are held out. Which pairs depends on
   the aim:

   - ``"verify"``: the pairs with the largest (verification occupancy × width of the confidence
     set) per sample (``verification_refinements``): π's run and a mixture of every agent's
     deviations from it, continued against τ. The point estimates must be good wherever a
     deviation could pay in the real game, not only where the certificate is loosest.
   - otherwise: the pairs with the largest first-order share of ε̄ per sample
     (``AgentBounds.pair_weight``: occupancy × the gap between the robust and the point
     expectation, summed over the agents whose bound exceeds ε; ``plan_refinements``). Its
     support is narrow (the optimistic best response and π's pessimistic run): the right target
     for tightening ε̄, a poor one for the point estimates (measured on Intersection φ5, seed 0:
     15 pairs got 1.7M samples in the first round, and a deviation M̃ valued at 0 gains 0.052 in
     the real game; with the verification weights, 292 pairs and 0.006).

A run that samples for ε̄ also (``AdaptiveRule.factored``, ``rollouts``): builds its sets from the
draws pooled per agent and factor key when the game declares ``FactoredTransitions``
(``certificate.factored``, from ``Sampler.log_draws``), and bounds J_j from below by fresh
rollouts of the candidate once the bounds expected from them would certify it
(``certificate.rollout_bound``; they get ``rollout_share`` of p, the sets the rest).

Repeated looks cost nothing extra in confidence: a pair's total is always one of the levels
base · growth^i (i ≤ ``max_rounds``) declared before the first draw, and (★) of
``certificate.confidence`` holds for every level of every pair at once (its failure budget is
split over the levels), so every round's ε̄ holds with probability ≥ 1 − p.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ..certificate.certify import Certificate, certify, raise_lower, with_rollout_bound
from ..certificate.confidence import ConfidenceSets, confidence_sets, projected_sets
from ..certificate.factored import DrawLog, FactorStreams, factored_confidence_sets
from ..certificate.robust_dp import RobustProblem, robust_bounds
from ..certificate.robust_punishment import robust_punishment_games
from ..certificate.rollout_bound import RolloutBound, rollout_bound
from ..errors import StateBudgetExceeded
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate
from ..markov.protocols import FactoredTransitions
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.nash_policy import NashPolicy
from ..nash.punishment import PunishmentGames
from ..spectrl.reward_machine import RewardMachine
from .adaptive_rule import AdaptiveRule
from .candidates import Candidate
from .robust_join import robust_problem_of
from .verification_occupancy import Occupancy, candidate_occupancy, verification_occupancy
from .verify import CandidateVerdict, nash_policy_of, verify_candidate

logger = logging.getLogger(__name__)

__all__ = ["AdaptiveRule", "AdaptiveEstimate", "RoundReport", "estimate_adaptively", "refine", "plan_refinements", "nash_policy_of",
           "verification_occupancy", "candidate_occupancy", "verification_refinements"]


@dataclass
class RoundReport:
    """What one adaptive round saw and did."""

    round: int
    samples: int
    epsilon_bound: float | None
    accepted: bool
    welfare: float = 0.0
    new_candidate: bool = True
    forecast: float | None = None
    pairs_refined: int = 0
    extra_samples: int = 0
    per_agent: list[float] = field(default_factory=list)


class AdaptiveEstimate(NamedTuple):
    """What ``estimate_adaptively`` returns."""

    games: PunishmentGames
    """The punishment games on the final M̃."""
    reports: list[RoundReport]
    """One report per round."""
    candidate: Candidate | None
    """The candidate the last round certified (or tried to): verify it first on the final M̃."""
    certificate: Certificate | None
    """Its certificate on the final M̃ (None if no round ended on it)."""
    verdict: CandidateVerdict | None = None
    """Its verdict on the final M̃ (None if it was verified on an earlier one only)."""
    sets_of: Callable[[EmpiricalGame], ConfidenceSets] | None = None
    """How its rounds built the confidence sets of a model (per pair, or pooled per factor; at the
    share of p the rollouts left): a certificate of another candidate on the final M̃ uses the same."""
    warnings: tuple[str, ...] = ()
    """What the run could not do as asked (a numeric budget below the first BFS-ESTIMATE)."""
    policy: NashPolicy | None = None
    """π ⋈ τ that ``certificate`` is of (τ the robust punishment with ``AdaptiveRule.robust_punishment``)."""


def _pair_totals(model: EmpiricalGame) -> npt.NDArray[np.int64]:
    """Draws so far per pair s·|A| + a of M̃ (cell-fixing and held-out together)."""
    return np.array([int(c.sum()) for row in model.counts for c in row], dtype=np.int64)


def _greedy_steps(
    score: np.ndarray, n_now: np.ndarray, *, top: int, growth: int, room: float, max_steps: int | None = None,
    shrink: float | None = None,
) -> dict[int, int]:
    """New totals per pair within ``room`` samples: greedily the step ×``growth`` with the largest
    expected drop of the score per sample (a step is taken to cut the pair's score by the factor
    ``shrink``, default ``growth``), a pair possibly several levels at once; at most ``max_steps`` steps."""
    cut = float(growth if shrink is None else shrink)
    heap = [(-sc * (1 - 1 / cut) / (n * (growth - 1)), f, float(sc), int(n))
            for f, (sc, n) in enumerate(zip(score.tolist(), n_now.tolist())) if sc > 1e-12 and n < top]
    heapq.heapify(heap)
    target: dict[int, int] = {}
    used = 0
    while heap and (max_steps is None or len(target) < max_steps):
        _, f, sc, n = heapq.heappop(heap)
        cost = n * (growth - 1)
        if used + cost > room:
            continue
        used += cost
        target[f] = n * growth
        if n * growth < top:
            sc /= cut
            heapq.heappush(heap, (-sc * (1 - 1 / cut) / (n * growth * (growth - 1)), f, sc, n * growth))
    return target


def verification_refinements(
    occupancy: Occupancy, sets: ConfidenceSets, model: EmpiricalGame, *, rule: AdaptiveRule, room: float,
) -> dict[tuple[int, int], int]:
    """Extra samples per pair for one round of ``sample_budget="verify"``, within ``room``.

    The simulation lemma bounds the error of a value on M̃ by Σ d(s, a) · ‖P̃(s, a, ·) − P(s, a, ·)‖₁
    over the occupancy d of the process it is the value of; so a pair's score is its occupancy in
    the verified processes (``verification_occupancy``: π's run and a mixture of every agent's
    deviations) × the width of its confidence set (Σ over its cells, the rest cell included, of
    u − l: what it does not know, unseen successors among it). Greedy steps ×growth by score per
    sample, a step taken to cut the width by √growth. Spread over every pair the verified values
    depend on, not only where the certificate is loosest.
    """
    num_a = model.num_joint_actions
    counts = _pair_totals(model)
    d_run, d_dev = occupancy
    score = (d_run + np.sum(d_dev, axis=0)) * sets.widths()
    step = _greedy_steps(score, counts, top=max(rule.levels), growth=rule.growth, room=room, shrink=math.sqrt(rule.growth))
    return {divmod(f, num_a): int(n - counts[f]) for f, n in step.items()}


def plan_refinements(
    problem: RobustProblem, sets: ConfidenceSets, model: EmpiricalGame, policy: Any, machines: Sequence[RewardMachine],
    certificate: Certificate, epsilon: float, *, rule: AdaptiveRule, room: float, forecast_last: bool = True,
    floors: Sequence[float] | None = None, project: Callable[[dict[int, int]], ConfidenceSets] | None = None,
) -> tuple[dict[tuple[int, int], int], float]:
    """Extra samples per pair for one round, within ``room``, and the forecast ε̄ after them.

    The round's room is spent in up to ``rule.forecasts`` chunks (fewer where a forecast costs more
    than ``rule.forecast_work`` allows). Each chunk goes to the pairs with the
    largest share of ε̄ per sample (``AgentBounds.pair_weight`` summed over the agents whose bound
    exceeds ε), and ε̄ is then *forecast* on ``projected_sets`` (the chosen pairs with their
    frequencies and more draws) so that the next chunk sees the deviation that would bind next, not
    the one already paid for. Planning stops once the forecast is ≤ ``rule.aim`` · ε. Forecasts
    only choose pairs; the certificate is always recomputed from what was actually drawn. With
    ``forecast_last=False`` the forecast after the last chunk (a whole robust DP, needed only for
    the returned figure) is skipped, and the figure returned is the one before that chunk.
    ``floors`` (per agent, a lower bound on J_j from elsewhere: rollouts) raise the forecast L_j as
    they raise the certificate's (``raise_lower``). ``project`` gives the sets as they would be with
    ``totals`` draws per pair (default: ``projected_sets``; factored sets re-pool their streams).
    """
    num_a = model.num_joint_actions
    counts = _pair_totals(model)
    top = max(rule.levels)
    totals: dict[int, int] = {}
    used = 0.0
    bounds = certificate.bounds
    forecast = certificate.epsilon_bound
    work = problem.entries * sum(m.num_states for m in machines)
    chunks = max(1, min(rule.forecasts, int(rule.forecast_work * room / max(work, 1))))
    for it in range(chunks + 1):
        if it == chunks and not forecast_last:
            break
        if it > 0:
            forecast_sets = project(totals) if project is not None else projected_sets(sets, model, totals)
            bounds = robust_bounds(model, forecast_sets, policy, machines, problem=problem)
            if floors is not None:
                bounds = raise_lower(bounds, floors)
            forecast = max(b.gain for b in bounds)
        if forecast <= rule.aim * epsilon or it == chunks:
            break
        loose = [b for b in bounds if b.gain > rule.aim * epsilon]
        score = np.sum([b.pair_weight for b in loose], axis=0)
        n_now = counts.copy()
        for f, n in totals.items():
            n_now[f] = n
        step = _greedy_steps(score, n_now, top=top, growth=rule.growth, room=(room - used) / (chunks - it))
        if not step:  # no step fits a chunk: the best one that fits what is left of the round
            step = _greedy_steps(score, n_now, top=top, growth=rule.growth, room=room - used, max_steps=1)
        if not step:
            break
        for f, n in step.items():
            used += n - n_now[f]
            totals[f] = n
    return {divmod(f, num_a): int(n - counts[f]) for f, n in totals.items()}, float(forecast)


def refine(
    sampler: Sampler, model: EmpiricalGame, extra: dict[tuple[int, int], int], *, rule: AdaptiveRule, max_states: int
) -> EmpiricalGame:
    """M̃ with ``extra[(s, a)]`` more draws of each pair (new states get ``rule.base`` per action with
    ``rule.split`` cell-fixing draws, BFS).

    A pair refined to the total N keeps its draws up to the level N / growth as cell-fixing ones and
    holds out the last N − N / growth (drawn after them); both totals are declared levels.
    """
    states = list(model.states)
    index = dict(model.index)
    nxt_rows = [list(r) for r in model.next_states]
    cnt_rows = [list(r) for r in model.counts]
    assert model.heldout_next is not None and model.heldout_counts is not None
    hn_rows = [list(r) for r in model.heldout_next]
    hc_rows = [list(r) for r in model.heldout_counts]
    joint = list(sampler.joint_actions)
    start = sampler.steps
    queue: deque[int] = deque()

    def ids_of(observed: dict[object, int]) -> dict[int, int]:
        out: dict[int, int] = {}
        for succ, c in observed.items():
            t = index.get(succ)
            if t is None:
                if len(states) >= max_states:
                    raise StateBudgetExceeded(f"adaptive BFS-ESTIMATE discovered more than max_states={max_states} states")
                t = index[succ] = len(states)
                states.append(succ)
                for rows in (nxt_rows, cnt_rows, hn_rows, hc_rows):
                    rows.append([])
                queue.append(t)
            out[t] = out.get(t, 0) + int(c)
        return out

    def store(s: int, a: int, prior: dict[int, int], held: dict[int, int]) -> None:
        acc = dict(prior)
        for k, c in held.items():
            acc[k] = acc.get(k, 0) + c
        keys = sorted(acc)
        nxt_rows[s][a] = np.array(keys, dtype=np.int64)
        cnt_rows[s][a] = np.array([acc[k] for k in keys], dtype=np.int64)
        hk = sorted(held)
        hn_rows[s][a] = np.array(hk, dtype=np.int64)
        hc_rows[s][a] = np.array([held[k] for k in hk], dtype=np.int64)

    for (s, a), n in sorted(extra.items()):
        if n <= 0:
            continue
        prior = {int(k): int(v) for k, v in zip(nxt_rows[s][a].tolist(), cnt_rows[s][a].tolist())}
        now = sum(prior.values())
        stage = (now + n) // rule.growth  # a jump of several levels first draws up to the level below the target,
        if stage > now:  # so that the held-out last batch is counted on cells that many draws fixed
            for k, c in ids_of(sampler.sample_counts(states[s], joint[a], stage - now)).items():
                prior[k] = prior.get(k, 0) + c
        store(s, a, prior, ids_of(sampler.sample_counts(states[s], joint[a], now + n - max(stage, now))))
    while queue:
        s = queue.popleft()
        for rows in (nxt_rows, cnt_rows, hn_rows, hc_rows):
            rows[s] = [np.zeros(0, dtype=np.int64)] * len(joint)
        for a, ja in enumerate(joint):
            first = ids_of(sampler.sample_counts(states[s], ja, rule.split))
            store(s, a, first, ids_of(sampler.sample_counts(states[s], ja, rule.base - rule.split)))
    return EmpiricalGame(
        agents=list(model.agents), action_sizes=model.action_sizes, joint_actions=list(model.joint_actions),
        states=states, horizon=model.horizon, samples_per_pair=model.samples_per_pair,
        next_states=nxt_rows, counts=cnt_rows, num_samples=model.num_samples + sampler.steps - start, index=index,
        heldout_next=hn_rows, heldout_counts=hc_rows, levels=model.levels,
    )


def estimate_adaptively(
    sampler: Sampler,
    machines: Sequence[RewardMachine],
    propose: Callable[[PunishmentGames], Candidate | None],
    *,
    horizon: int,
    epsilon: float,
    delta: float,
    p: float,
    max_states: int,
    solver: ZeroSumSolver,
    rule: AdaptiveRule | None = None,
    budget: str | int = "verify",
) -> AdaptiveEstimate:
    """BFS-ESTIMATE with ``rule.base`` per pair, then refinement rounds until ``propose``'s candidate
    is PAC-certified or the budget is spent (module docstring).

    Args:
        sampler: the run's counting sampler (every step is counted under the phase "estimation").
        machines: ℛ_j per agent.
        propose: the best candidate given the punishment games on the current M̃ (None: stop).
        horizon, epsilon, delta, p, max_states: H, ε, δ, p and BFS-ESTIMATE's state budget.
        solver: the run's zero-sum solver.
        rule: the adaptive rule.
        budget: ``"verify"``, ``"certify"`` or a number of samples (module docstring, step 3).

    Returns:
        The punishment games on the final M̃, one report per round, the candidate the last round
        certified (or tried to: verify it first on the final M̃) and its certificate there.
    """
    rule = rule or AdaptiveRule()
    warnings: list[str] = []
    start = sampler.steps
    factored = rule.factored and budget != "verify" and isinstance(sampler.game, FactoredTransitions)
    robust = rule.robust_punishment and budget != "verify"
    log = sampler.log_draws() if factored else None
    with sampler.phase("estimation"):
        model = bfs_estimate(
            sampler, samples_per_pair=rule.base, horizon=horizon, max_states=max_states, split=rule.split, levels=rule.levels,
        )
    first = sampler.steps - start
    fallback = rule.estimate_factor * first
    if budget == "verify":
        total, rounds = fallback, rule.verify_rounds
    elif budget == "certify":
        total, rounds = rule.budget_factor * first, rule.max_rounds
    else:
        total, rounds, fallback = float(max(int(budget), first)), rule.max_rounds, float("inf")
        if int(budget) < first:
            warnings.append(
                f"sample_budget={int(budget)} is below the {first} samples of the first BFS-ESTIMATE ({rule.base} per "
                f"state and joint action, every state it found): the run drew those and no more"
            )
            logger.warning(warnings[-1])
    fallback = min(total, fallback)
    reports: list[RoundReport] = []
    games = PunishmentGames.solve(model, machines, solver, sampler.report)
    max_pairs = max_states * model.num_joint_actions
    sets_p = rule.sets_p(p, budget)
    rollouts = _Rollouts(rule, p, machines, horizon, sampler) if rule.uses_rollouts(budget) else None
    pooled = _PooledSets(sampler, log, sets_p) if log is not None else None

    def sets_of(m: EmpiricalGame) -> ConfidenceSets:
        return pooled.sets(m) if pooled is not None else confidence_sets(m, sets_p, max_pairs=max_pairs)

    incumbent: tuple[Candidate, CandidateVerdict] | None = None
    current: CandidateVerdict | None = None  # the incumbent's verdict on the current M̃
    final: Certificate | None = None
    final_policy: NashPolicy | None = None
    since = 0
    for r in range(rounds + 1):
        sampler.report("adaptive estimation", r, rounds + 1)
        candidate = propose(games)
        if candidate is None:
            break
        verdict = verify_candidate(candidate, games, epsilon=epsilon, delta=delta)
        fresh = True
        if incumbent is not None and incumbent[0] is not candidate:
            kept = verify_candidate(incumbent[0], games, epsilon=epsilon, delta=delta)
            gain = max(d - j for d, j in zip(kept.deviations, kept.scores))
            if kept.accepted and kept.welfare >= verdict.welfare - rule.switch_margin and gain <= rule.keep_gain * epsilon:
                candidate, verdict, fresh = incumbent[0], kept, False
        if fresh:
            since = r  # the round this candidate was first proposed in
        incumbent = (candidate, verdict)
        current = verdict
        sets = sets_of(model)
        project = (lambda totals, m=model: pooled.projected(m, totals)) if pooled is not None else None
        problem: RobustProblem | None = None
        policy: NashPolicy | None = None
        cert: Certificate | None = None
        punish = games
        if budget != "verify" or r == rounds:  # "verify" aims at the point estimates: ε̄ of its last round only
            punish = robust_punishment_games(games, sets, solver) if robust else games
            policy = nash_policy_of(verdict, punish)
            problem = robust_problem_of(verdict.support, punish, sets, policy)
            # the last round's pair weights would only say where to sample after it
            cert = certify(model, policy, machines, p=p, sets=sets, problem=problem, weights=r < rounds)
            if rollouts is not None and not cert.certifies(epsilon):
                cert = rollouts.raise_lower(cert, candidate, policy, verdict.scores, epsilon)
            final, final_policy = cert, policy
        report = RoundReport(
            r, sampler.steps - start, cert.epsilon_bound if cert is not None else None, verdict.accepted, verdict.welfare,
            fresh, per_agent=[b.gain for b in cert.bounds] if cert is not None else [],
        )
        reports.append(report)
        if r == rounds or (cert is not None and verdict.accepted and cert.certifies(epsilon)):
            break
        judged = r >= rule.judge_after and r > since  # a candidate is judged once it has been refined for
        if cert is not None and problem is not None and total > fallback and judged:  # a round: can the rest certify it?
            _, whole = plan_refinements(problem, sets, model, policy, machines, cert, epsilon, rule=rule,
                                        room=start + total - sampler.steps, floors=rollouts and rollouts.floors(candidate, verdict.scores),
                                        project=project)
            report.forecast = whole
            if whole > rule.give_up * epsilon:
                total = fallback  # no: sample only as much as a good estimate needs
        room = (start + total - sampler.steps) / (rounds - r)
        if budget != "verify":  # rounds that sample for ε̄ grow geometrically (AdaptiveRule.round_growth)
            room = min(room, rule.round_growth * (sampler.steps - start))
        if room <= 0:
            break
        if budget == "verify":  # where the verified values depend on M̃
            extra = verification_refinements(candidate_occupancy(verdict.support, games, sets), sets, model, rule=rule,
                                             room=room)
        else:  # where ε̄ is loosest
            assert cert is not None and problem is not None
            extra, _ = plan_refinements(problem, sets, model, policy, machines, cert, epsilon, rule=rule, room=room,
                                        forecast_last=False, floors=rollouts and rollouts.floors(candidate, verdict.scores), project=project)
        if not extra:
            break
        report.pairs_refined, report.extra_samples = len(extra), int(sum(extra.values()))
        del problem, sets, cert, policy, punish  # this round's robust DP: not held while the next one is built
        final = current = None
        with sampler.phase("estimation"):
            model = refine(sampler, model, extra, rule=rule, max_states=max_states)
        del games
        games = PunishmentGames.solve(model, machines, solver, sampler.report)
    sampler.report("adaptive estimation", len(reports), len(reports))
    return AdaptiveEstimate(games, reports, incumbent[0] if incumbent is not None else None, final, current, sets_of,
                            tuple(warnings), final_policy if final is not None else None)


class _PooledSets:
    """The factored confidence sets of one run (``certificate.factored``): its estimation draws in
    the order drawn, pooled per agent and factor key."""

    def __init__(self, sampler: Sampler, log: DrawLog, p: float) -> None:
        self.game, self.log, self.p = sampler.game, log, p
        self.streams = FactorStreams(sampler.game)
        self.seed = int(sampler.rng.spawn(1)[0].integers(2**31 - 1))

    def sets(self, model: EmpiricalGame) -> ConfidenceSets:
        """The sets of every pair of ``model`` from the draws so far."""
        self.streams.update(self.log)
        return factored_confidence_sets(model, self.streams, self.game, self.p, seed=self.seed)

    def projected(self, model: EmpiricalGame, totals: dict[int, int]) -> ConfidenceSets:
        """A forecast: the sets as if pair f had ``totals[f]`` draws, the new ones with its frequencies."""
        extra = []
        for f, total in sorted(totals.items()):
            s, a = divmod(f, model.num_joint_actions)
            cnt = model.counts[s][a]
            n_new = int(total) - int(cnt.sum())
            if n_new <= 0:
                continue
            share = np.round(cnt / max(int(cnt.sum()), 1) * n_new).astype(np.int64)
            succ = {model.states[x]: int(c) for x, c in zip(model.next_states[s][a].tolist(), share.tolist()) if c}
            extra.append((model.states[s], model.joint_actions[a], succ))
        self.streams.update(self.log)
        return factored_confidence_sets(model, self.streams, self.game, self.p, seed=self.seed, extra=extra)


class _Rollouts:
    """The rollout bounds of one adaptive run: one batch of ``rule.rollouts`` per candidate π (π is
    fixed by then), drawn the first time a round's robust bound does not certify it but the bounds
    expected from the rollouts would; at most one new candidate per round, so at most max_rounds + 1
    batches share ``rule.rollout_share`` · p. Until they are drawn, the expected bounds steer where
    the rounds sample (for U_j, where the rollouts will bound L_j)."""

    def __init__(self, rule: AdaptiveRule, p: float, machines: Sequence[RewardMachine], horizon: int, sampler: Sampler) -> None:
        self.rule, self.machines, self.horizon, self.sampler = rule, machines, horizon, sampler
        self.alpha = rule.rollout_alpha(p, len(machines))
        self.rng = sampler.rng.spawn(1)[0]
        self.drawn: list[tuple[Candidate, RolloutBound]] = []

    def bound_of(self, candidate: Candidate) -> RolloutBound | None:
        return next((b for c, b in self.drawn if c is candidate), None)

    def expected(self, scores: Sequence[float]) -> list[float]:
        """What the rollouts are expected to give, from Ĵ_j on M̃: Ĵ_j less a Clopper-Pearson width,
        sqrt(2 Ĵ (1 − Ĵ) log(1/α) / N) + log(1/α) / N (a forecast, never a bound)."""
        z, n = math.log(1.0 / self.alpha), float(self.rule.rollouts)
        return [max(0.0, j - math.sqrt(2.0 * j * (1.0 - j) * z / n) - z / n) for j in scores]

    def floors(self, candidate: Candidate, scores: Sequence[float]) -> list[float]:
        """L^roll_j of the candidate if its rollouts were drawn, else what they are expected to give:
        the rounds sample for U_j where the rollouts will bound L_j."""
        bound = self.bound_of(candidate)
        return list(bound.lower) if bound is not None else self.expected(scores)

    def raise_lower(self, cert: Certificate, candidate: Candidate, policy: Any, scores: Sequence[float],
                    epsilon: float) -> Certificate:
        """``cert`` with the candidate's rollout bounds; they are drawn (once per candidate) only when
        the bounds expected from them would certify it now, since they cost N episodes."""
        bound = self.bound_of(candidate)
        if bound is None:
            expected = raise_lower(cert.bounds, self.expected(scores))
            if len(self.drawn) > self.rule.max_rounds or max(b.gain for b in expected) > epsilon:
                return cert
            with self.sampler.phase("evaluation"):
                bound = rollout_bound(self.sampler, policy, self.machines, horizon=self.horizon, rollouts=self.rule.rollouts,
                                      alpha=self.alpha, rng=self.rng)
            self.drawn.append((candidate, bound))
        return with_rollout_bound(cert, bound)


def report_json(reports: Sequence[RoundReport]) -> list[dict[str, Any]]:
    """The rounds as plain JSON."""
    return [asdict(r) for r in reports]
