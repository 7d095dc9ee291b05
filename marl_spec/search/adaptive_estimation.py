"""Adaptive BFS-ESTIMATE: sample more where the certificate of the current candidate is loose.

Alg. 5 spends the same K on every (state, joint action). Most pairs hardly matter for a given
candidate π ⋈ τ: the certificate ε̄ (``marl_spec.certificate``) depends on a pair in proportion to
how often π's run, or a deviator's optimistic best response against τ, plays it, times how loose
its confidence set is. The rule, the same for every game:

1. BFS-ESTIMATE with ``base`` samples per pair (every state, every joint action), the first tenth
   of each pair's draws fixing its cells and the rest held out (``bfs_estimate(split=…)``).
2. Propose the best candidate on M̃, verify it (Alg. 6), build π ⋈ τ (PUNSTRAT) and certify it.
3. Stop when ε̄ ≤ ε (PAC-certified) or the budget (``budget_factor`` × the first BFS-ESTIMATE's
   samples) is spent.
4. Otherwise refine the pairs with the largest first-order share of ε̄ per sample
   (``AgentBounds.pair_weight``: occupancy × the gap between the robust and the point expectation,
   summed over the agents whose bound exceeds ε), each ×``growth``, within this round's share of
   the budget. A refined pair's earlier draws fix its new cells and the new draws are held out.

Repeated looks cost nothing extra in confidence: a pair's total is always one of the levels
base · growth^i (i ≤ ``max_rounds``) declared before the first draw, and (★) of
``certificate.confidence`` holds for every level of every pair at once (its failure budget is
split over the levels), so every round's ε̄ holds with probability ≥ 1 − p.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..certificate.certify import Certificate, certify
from ..certificate.confidence import confidence_sets
from ..errors import StateBudgetExceeded
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.nash_policy import NashPolicy
from ..nash.punishment import PunishmentGames, punishment_tables
from ..spectrl.reward_machine import RewardMachine
from .candidates import Candidate
from .verify import CandidateVerdict, verify_candidate

__all__ = ["AdaptiveRule", "RoundReport", "estimate_adaptively", "refine", "choose_refinements", "nash_policy_of"]


@dataclass(frozen=True)
class AdaptiveRule:
    """The adaptive estimation rule (one rule for every game).

    Attributes:
        base: samples per (state, joint action) of the first BFS-ESTIMATE.
        budget_factor: the total may grow to this multiple of the first BFS-ESTIMATE's samples
            (40: on average the published K = 2000 per pair, spent where the certificate needs it).
        growth: a refined pair's sample count is multiplied by this factor.
        max_rounds: refinement rounds at most; also the top level (levels base · growth^i, i ≤ max_rounds).
    """

    base: int = 50
    budget_factor: float = 40.0
    growth: int = 4
    max_rounds: int = 6

    @property
    def levels(self) -> tuple[int, ...]:
        """The per-pair totals a pair can have, fixed before the first draw."""
        return tuple(self.base * self.growth**i for i in range(self.max_rounds + 1))

    @property
    def split(self) -> int:
        """Draws of a new pair that fix its cells (a tenth of ``base``, at least one)."""
        return max(1, self.base // 10)


@dataclass
class RoundReport:
    """What one adaptive round saw and did."""

    round: int
    samples: int
    epsilon_bound: float | None
    accepted: bool
    pairs_refined: int = 0
    extra_samples: int = 0
    per_agent: list[float] = field(default_factory=list)


def nash_policy_of(verdict: CandidateVerdict, games: PunishmentGames) -> NashPolicy:
    """π ⋈ τ for a verified candidate, accepted or not (PUNSTRAT's tables on its support)."""
    tables = punishment_tables(verdict.support, games.model, games.tops)
    states = games.model.states
    punishments = [{(t, states[s], q): dist for (t, s, q), dist in table.items()} for table in tables]
    return NashPolicy(verdict.candidate.policy, games.machines, punishments)


def choose_refinements(
    certificate: Certificate, model: EmpiricalGame, epsilon: float, *, levels: Sequence[int], growth: int, room: float,
) -> dict[tuple[int, int], int]:
    """Extra samples per pair, within ``room``: greedily the step (a pair from its level to the next)
    with the largest expected drop of ε̄ per sample, a pair possibly several levels at once.

    A pair's share of ε̄ is its ``pair_weight`` summed over the agents whose bound exceeds ε; a step
    ×``growth`` is taken to cut that share by the factor ``growth`` (its rest cell's bound falls
    like 1/n), i.e. to save share · (1 − 1/growth) for n · (growth − 1) samples.
    """
    loose = [b for b in certificate.bounds if b.gain > epsilon] or list(certificate.bounds)
    score = np.sum([b.pair_weight for b in loose], axis=0)
    num_a = model.num_joint_actions
    counts = np.array([int(c.sum()) for row in model.counts for c in row], dtype=np.int64)
    top = max(levels)
    heap = [(-sc * (1 - 1 / growth) / (n * (growth - 1)), f, float(sc), int(n))
            for f, (sc, n) in enumerate(zip(score.tolist(), counts.tolist())) if sc > 1e-12 and n < top]
    heapq.heapify(heap)
    target: dict[int, int] = {}
    used = 0
    while heap:
        _, f, sc, n = heapq.heappop(heap)
        cost = n * (growth - 1)
        if used + cost > room:
            continue
        used += cost
        target[f] = n * growth
        if n * growth < top:
            sc /= growth
            heapq.heappush(heap, (-sc * (1 - 1 / growth) / (n * growth * (growth - 1)), f, sc, n * growth))
    return {divmod(f, num_a): int(n - counts[f]) for f, n in target.items()}


def refine(
    sampler: Sampler, model: EmpiricalGame, extra: dict[tuple[int, int], int], *, rule: AdaptiveRule, max_states: int
) -> EmpiricalGame:
    """M̃ with ``extra[(s, a)]`` more draws of each pair, held out (new states get ``rule.base`` per
    action with ``rule.split`` cell-fixing draws, BFS)."""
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
        if n > 0:
            prior = {int(k): int(v) for k, v in zip(nxt_rows[s][a].tolist(), cnt_rows[s][a].tolist())}
            store(s, a, prior, ids_of(sampler.sample_counts(states[s], joint[a], n)))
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
) -> tuple[PunishmentGames, list[RoundReport]]:
    """BFS-ESTIMATE with ``rule.base`` per pair, then refinement rounds until ``propose``'s candidate
    is PAC-certified or the budget is spent (module docstring).

    Args:
        sampler: the run's counting sampler (every step is counted under the phase "estimation").
        machines: ℛ_j per agent.
        propose: the best candidate given the punishment games on the current M̃ (None: stop).
        horizon, epsilon, delta, p, max_states: H, ε, δ, p and BFS-ESTIMATE's state budget.
        solver: the run's zero-sum solver.
        rule: the adaptive rule.

    Returns:
        The punishment games on the final M̃ and one report per round.
    """
    rule = rule or AdaptiveRule()
    start = sampler.steps
    with sampler.phase("estimation"):
        model = bfs_estimate(
            sampler, samples_per_pair=rule.base, horizon=horizon, max_states=max_states, split=rule.split, levels=rule.levels,
        )
    budget = rule.budget_factor * (sampler.steps - start)
    reports: list[RoundReport] = []
    games = PunishmentGames.solve(model, machines, solver)
    max_pairs = max_states * model.num_joint_actions
    for r in range(rule.max_rounds + 1):
        candidate = propose(games)
        if candidate is None:
            break
        verdict = verify_candidate(candidate, games, epsilon=epsilon, delta=delta)
        cert = certify(model, nash_policy_of(verdict, games), machines, p=p, sets=confidence_sets(model, p, max_pairs=max_pairs))
        report = RoundReport(r, sampler.steps - start, cert.epsilon_bound, verdict.accepted, per_agent=[b.gain for b in cert.bounds])
        reports.append(report)
        if (verdict.accepted and cert.certifies(epsilon)) or r == rule.max_rounds:
            break
        room = (start + budget - sampler.steps) / (rule.max_rounds - r)
        extra = choose_refinements(cert, model, epsilon, levels=rule.levels, growth=rule.growth, room=room)
        if not extra:
            break
        report.pairs_refined, report.extra_samples = len(extra), int(sum(extra.values()))
        with sampler.phase("estimation"):
            model = refine(sampler, model, extra, rule=rule, max_states=max_states)
        games = PunishmentGames.solve(model, machines, solver)
    return games, reports


def report_json(reports: Sequence[RoundReport]) -> list[dict[str, Any]]:
    """The rounds as plain JSON."""
    return [asdict(r) for r in reports]
