"""Adaptive BFS-ESTIMATE, the default estimation: sample more where the current candidate's values depend on M̃.

Alg. 5 spends the same K on every (state, joint action). Most pairs hardly matter for a given
candidate π ⋈ τ: the values VERIFYNASH compares (Ĵ_j, dev_j), and the certificate ε̄
(``marl_spec.certificate``), depend on a pair in proportion to how often the processes they are the
values of play it, times how loose its estimate is. The rule, the same for every game:

1. BFS-ESTIMATE with ``base`` samples per pair (every state, every joint action), the first tenth
   of each pair's draws fixing its cells and the rest held out (``bfs_estimate(split=…)``);
   a refined pair's draws are added by ``markov.estimate.add_draws``.
2. Propose the best candidate on M̃, verify it (Alg. 6), build π ⋈ τ (PUNSTRAT) and certify it
   (with ``"verify"``, in the last round only: its rounds need no ε̄ to place their samples).
3. Stop when ε̄ ≤ ε (PAC-certified) or the budget is spent. The budget depends on what the run
   samples for (``SearchConfig.sample_budget``):

   - ``"certify"`` (the default): ``budget_factor`` × the first BFS-ESTIMATE's samples, in
     ``max_rounds`` rounds. When, from round ``judge_after`` on, even the whole remaining budget is
     forecast (``refinements.plan_refinements``) to leave the candidate's ε̄ > ``give_up`` · ε, the budget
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
     set) per sample (``refinements.verification_refinements``): π's run and a mixture of every agent's
     deviations from it, continued against τ. The point estimates must be good wherever a
     deviation could pay in the real game, not only where the certificate is loosest.
   - otherwise: the pairs with the largest first-order share of ε̄ per sample
     (``AgentBounds.pair_weight``: occupancy × the gap between the robust and the point
     expectation, summed over the agents whose bound exceeds ε; ``refinements.plan_refinements``). Its
     support is narrow (the optimistic best response and π's pessimistic run): the right target
     for tightening ε̄, a poor one for the point estimates, which is why the cheap mode, which
     does not aim at ε̄, spreads its samples over every deviation instead.

A run that samples for ε̄ also (``AdaptiveRule.factored``, ``rollouts``): builds its sets from the
draws pooled per agent and factor key when the game declares ``FactoredTransitions``
(``pooled``, ``certificate.factored``, from ``Sampler.log_draws``), and bounds J_j from below by fresh
rollouts of the candidate once the bounds expected from them would certify it
(``rollouts``, ``certificate.rollout_bound``; they get ``rollout_share`` of p, the sets the rest).

Repeated looks cost nothing extra in confidence: a pair's total is always one of the levels
base · growth^i (i ≤ ``max_level``) declared before the first draw, and (★) of
``certificate.confidence`` holds for every level of every pair at once (its failure budget is
split over the levels), so every round's ε̄ holds with probability ≥ 1 − p.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ...certificate.certify import Certificate, certify
from ...certificate.confidence import ConfidenceSets, confidence_sets
from ...certificate.occupancy import candidate_occupancy
from ...certificate.robust_dp import RobustProblem
from ...certificate.robust_punishment import robust_punishment_games
from ...certificate.support_problem import robust_problem_of
from ...markov.empirical import EmpiricalGame
from ...markov.estimate import add_draws, bfs_estimate
from ...markov.protocols import FactoredTransitions
from ...markov.sampler import Sampler
from ...nash.matrix_game import ZeroSumSolver
from ...nash.nash_policy import NashPolicy
from ...nash.punishment import PunishmentGames
from ...spectrl.reward_machine import RewardMachine
from ..candidates import Candidate, CandidateContext
from ..verify import CandidateVerdict, nash_policy_of, verify_candidate
from .pooled import PooledSets
from .refinements import plan_refinements, verification_refinements
from .rollouts import RolloutBounds
from .rule import AdaptiveRule
from .stage import Estimate, Proposer, RoundReport

logger = logging.getLogger(__name__)

__all__ = ["AdaptiveEstimation", "SampleBudget", "estimate_adaptively", "refine", "sample_budget"]


@dataclass(frozen=True)
class AdaptiveEstimation:
    """``samples_per_pair="adaptive"``: BFS-ESTIMATE in rounds (module docstring).

    Attributes:
        rule: the adaptive rule (``SearchConfig.estimation``).
        budget: what the rounds sample for: ``"certify"``, ``"verify"`` or a number of samples
            (``SearchConfig.sample_budget`` as resolved).
    """

    rule: AdaptiveRule
    budget: str | int

    def estimate(self, context: CandidateContext, propose: Proposer) -> Estimate:
        """The rounds on the run's sampler, refining for ``propose``'s candidate.

        Raises:
            ValueError: the context has no solver.
            StateBudgetExceeded: more than ``config.max_states`` states were discovered.
        """
        if context.solver is None:
            raise ValueError("the estimation stage needs the run's zero-sum solver: set CandidateContext.solver")
        config = context.config
        return estimate_adaptively(
            context.sampler, context.machines, propose, horizon=context.horizon, epsilon=config.epsilon,
            delta=config.delta, p=config.p, max_states=config.max_states, solver=context.solver, rule=self.rule,
            budget=self.budget,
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
) -> Estimate:
    """BFS-ESTIMATE with ``rule.base`` per pair, then refinement rounds until ``propose``'s candidate
    is PAC-certified or the budget is spent (module docstring).

    Args:
        sampler: the run's counting sampler (every step is counted under the phase "estimation").
        machines: ℛ_j per agent.
        propose: the best candidate given the punishment games on the current M̃ (None: stop).
        horizon, epsilon, delta, p, max_states: H, ε, δ, p and BFS-ESTIMATE's state budget.
        solver: the run's zero-sum solver.
        rule: the adaptive rule (default: ``AdaptiveRule()``).
        budget: ``"verify"``, ``"certify"`` or a number of samples (module docstring, step 3).

    Returns:
        The punishment games on the final M̃, one report per round, the candidate the last round
        certified (or tried to: verify it first on the final M̃), its verdict and certificate there.
    """
    run = _Rounds(sampler, machines, horizon=horizon, epsilon=epsilon, delta=delta, p=p, max_states=max_states,
                  solver=solver, rule=rule or AdaptiveRule(), budget=budget)
    return run.estimate(propose)


@dataclass(frozen=True)
class SampleBudget:
    """How much a run may sample in all and in how many rounds (module docstring, step 3).

    Attributes:
        total: estimation samples at most (the first BFS-ESTIMATE's included).
        rounds: refinement rounds at most.
        fallback: what ``total`` shrinks to once certification is forecast out of reach.
        warnings: what could not be done as asked.
    """

    total: float
    rounds: int
    fallback: float
    warnings: tuple[str, ...] = ()


def sample_budget(rule: AdaptiveRule, budget: str | int, first: int) -> SampleBudget:
    """The budget of a run whose first BFS-ESTIMATE drew ``first`` samples."""
    fallback = rule.estimate_factor * first
    warnings: tuple[str, ...] = ()
    if budget == "verify":
        total, rounds = fallback, rule.verify_rounds
    elif budget == "certify":
        total, rounds = rule.budget_factor * first, rule.max_rounds
    else:
        total, rounds, fallback = float(max(int(budget), first)), rule.max_rounds, float("inf")
        if int(budget) < first:
            warnings = ((
                f"sample_budget={int(budget)} is below the {first} samples of the first BFS-ESTIMATE ({rule.base} per "
                f"state and joint action, every state it found): the run drew those and no more"
            ),)
            logger.warning(warnings[0])
    return SampleBudget(total, rounds, min(total, fallback), warnings)


def refine(
    sampler: Sampler, model: EmpiricalGame, extra: dict[tuple[int, int], int], *, rule: AdaptiveRule, max_states: int
) -> EmpiricalGame:
    """M̃ with ``extra[(s, a)]`` more draws of each pair, on the rule's levels (``markov.estimate.add_draws``:
    a pair refined to N holds out its last N − N / growth draws; new states get ``rule.base`` per action).

    Raises:
        ValueError: ``model`` kept no held-out draws.
        StateBudgetExceeded: more than ``max_states`` states were discovered.
    """
    return add_draws(sampler, model, extra, growth=rule.growth, new_pair_samples=rule.base, max_states=max_states)


@dataclass(frozen=True)
class _Bound:
    """ε̄ of a round's π ⋈ τ: the policy, the robust DP's graph and the certificate."""

    policy: NashPolicy
    problem: RobustProblem
    certificate: Certificate


@dataclass
class _Round:
    """One round's candidate, its verdict on the round's M̃ and, where the round bounds ε̄, its bound."""

    candidate: Candidate
    verdict: CandidateVerdict
    fresh: bool
    sets: ConfidenceSets
    bound: _Bound | None = None


class _Rounds:
    """The state of one adaptive run between its rounds: M̃, its punishment games, the budget left,
    the incumbent candidate and the last round's certificate."""

    def __init__(self, sampler: Sampler, machines: Sequence[RewardMachine], *, horizon: int, epsilon: float,
                 delta: float, p: float, max_states: int, solver: ZeroSumSolver, rule: AdaptiveRule,
                 budget: str | int) -> None:
        self.sampler, self.machines, self.horizon, self.solver = sampler, machines, horizon, solver
        self.epsilon, self.delta, self.p, self.max_states = epsilon, delta, p, max_states
        self.rule, self.budget = rule, budget
        self.start = sampler.steps
        factored = rule.factored and budget != "verify" and isinstance(sampler.game, FactoredTransitions)
        self.robust = rule.robust_punishment and budget != "verify"
        log = sampler.log_draws() if factored else None
        with sampler.phase("estimation"):
            self.model = bfs_estimate(sampler, samples_per_pair=rule.base, horizon=horizon, max_states=max_states,
                                      split=rule.split, levels=rule.levels)
        self.limits = sample_budget(rule, budget, sampler.steps - self.start)
        self.total = self.limits.total  # shrinks to limits.fallback once certification is out of reach
        self.reports: list[RoundReport] = []
        self.games = PunishmentGames.solve(self.model, machines, solver, sampler.report)
        self.max_pairs = max_states * self.model.num_joint_actions
        self.sets_p = rule.sets_p(p, budget)
        self.rollouts = RolloutBounds(rule, p, machines, horizon, sampler) if rule.uses_rollouts(budget) else None
        self.pooled = PooledSets(sampler, log, self.sets_p) if log is not None else None
        self.incumbent: tuple[Candidate, CandidateVerdict] | None = None
        self.current: CandidateVerdict | None = None  # the incumbent's verdict on the current M̃
        self.final: Certificate | None = None
        self.final_policy: NashPolicy | None = None
        self.since = 0  # the round the incumbent was first proposed in

    def sets_of(self, model: EmpiricalGame) -> ConfidenceSets:
        """The confidence sets of ``model`` as this run builds them (pooled per factor, or per pair)."""
        if self.pooled is not None:
            return self.pooled.sets(model)
        return confidence_sets(model, self.sets_p, max_pairs=self.max_pairs)

    def estimate(self, propose: Callable[[PunishmentGames], Candidate | None]) -> Estimate:
        """Round after round: propose, bound, stop or refine (module docstring, steps 2-4)."""
        rounds = self.limits.rounds
        for r in range(rounds + 1):
            self.sampler.report("adaptive estimation", r, rounds + 1)
            candidate = propose(self.games)
            if candidate is None:
                break
            this = self._bound(self._choose(candidate, r), r)
            report = self._report(r, this)
            if r == rounds or (this.bound is not None and this.verdict.accepted
                               and this.bound.certificate.certifies(self.epsilon)):
                break
            extra = self._refinements(r, this, report)
            if not extra:
                break
            report.pairs_refined, report.extra_samples = len(extra), int(sum(extra.values()))
            del this  # this round's robust DP: not held while the next one is built
            self._refine(extra)
        self.sampler.report("adaptive estimation", len(self.reports), len(self.reports))
        return Estimate(
            punishment=self.games, samples_per_pair=self.rule.base, rounds=tuple(self.reports),
            incumbent=self.incumbent[0] if self.incumbent is not None else None, certificate=self.final,
            verdict=self.current, sets_of=self.sets_of, warnings=self.limits.warnings,
            policy=self.final_policy if self.final is not None else None,
        )

    def _choose(self, candidate: Candidate, r: int) -> _Round:
        """The round's candidate: the proposed one, unless the incumbent still passes on this M̃, is
        within ``switch_margin`` of its welfare and its gain is at most ``keep_gain`` · ε."""
        verdict = verify_candidate(candidate, self.games, epsilon=self.epsilon, delta=self.delta)
        fresh = True
        if self.incumbent is not None and self.incumbent[0] is not candidate:
            kept = verify_candidate(self.incumbent[0], self.games, epsilon=self.epsilon, delta=self.delta)
            gain = max(d - j for d, j in zip(kept.deviations, kept.scores))
            if (kept.accepted and kept.welfare >= verdict.welfare - self.rule.switch_margin
                    and gain <= self.rule.keep_gain * self.epsilon):
                candidate, verdict, fresh = self.incumbent[0], kept, False
        if fresh:
            self.since = r
        self.incumbent = (candidate, verdict)
        self.current = verdict
        return _Round(candidate, verdict, fresh, self.sets_of(self.model))

    def _bound(self, this: _Round, r: int) -> _Round:
        """ε̄ of the round's π ⋈ τ (with ``"verify"``, in the last round only: its rounds need no ε̄
        to place their samples), its rollout bounds raised where they would certify it."""
        if self.budget == "verify" and r < self.limits.rounds:
            return this
        punish = robust_punishment_games(self.games, this.sets, self.solver) if self.robust else self.games
        policy = nash_policy_of(this.verdict, punish, this.sets)
        problem = robust_problem_of(this.verdict.support, punish, this.sets, policy)
        # the last round's pair weights would only say where to sample after it
        cert = certify(self.model, policy, self.machines, p=self.p, sets=this.sets, problem=problem,
                       weights=r < self.limits.rounds)
        if self.rollouts is not None and not cert.certifies(self.epsilon):
            cert = self.rollouts.raise_lower(cert, this.candidate, policy, this.verdict.scores, self.epsilon,
                                             self.sampler.steps - self.start)
        this.bound = _Bound(policy, problem, cert)
        self.final, self.final_policy = cert, policy
        return this

    def _report(self, r: int, this: _Round) -> RoundReport:
        cert = this.bound.certificate if this.bound is not None else None
        report = RoundReport(
            r, self.sampler.steps - self.start, cert.epsilon_bound if cert is not None else None, this.verdict.accepted,
            this.verdict.welfare, this.fresh, per_agent=[b.gain for b in cert.bounds] if cert is not None else [],
        )
        self.reports.append(report)
        return report

    def _floors(self, this: _Round) -> list[float] | None:
        if self.rollouts is None:
            return None
        return self.rollouts.floors(this.candidate, this.verdict.scores, self.sampler.steps - self.start)

    def _project(self, sets: ConfidenceSets) -> Callable[[dict[int, int]], ConfidenceSets] | None:
        """The forecast sets with more draws of some pairs, on the cells of ``sets`` (pooled sets
        re-pool their streams)."""
        pooled, model = self.pooled, self.model
        return (lambda totals: pooled.projected(model, totals, sets)) if pooled is not None else None

    def _plan(self, this: _Round, bound: _Bound, room: float, *,
              forecast_last: bool) -> tuple[dict[tuple[int, int], int], float]:
        """``refinements.plan_refinements`` for the round's bound."""
        return plan_refinements(bound.problem, this.sets, self.model, bound.policy, self.machines, bound.certificate,
                                self.epsilon, rule=self.rule, room=room, forecast_last=forecast_last,
                                floors=self._floors(this), project=self._project(this.sets))

    def _refinements(self, r: int, this: _Round, report: RoundReport) -> dict[tuple[int, int], int]:
        """The extra draws per pair of the round after ``r`` (none: stop), within its share of the
        budget; from round ``judge_after`` on, a candidate the whole remaining budget is forecast not to
        certify shrinks the budget to the fallback."""
        judged = r >= self.rule.judge_after and r > self.since  # a candidate is judged once a round refined for it
        if this.bound is not None and self.total > self.limits.fallback and judged:
            _, whole = self._plan(this, this.bound, self.start + self.total - self.sampler.steps, forecast_last=True)
            report.forecast = whole
            if whole > self.rule.give_up * self.epsilon:
                self.total = self.limits.fallback  # no: sample only as much as a good estimate needs
        room = (self.start + self.total - self.sampler.steps) / (self.limits.rounds - r)
        if self.budget != "verify":  # rounds that sample for ε̄ grow geometrically (AdaptiveRule.round_growth)
            room = min(room, self.rule.round_growth * (self.sampler.steps - self.start))
        if room <= 0:
            return {}
        if self.budget == "verify" or this.bound is None:  # where the verified values depend on M̃
            occupancy = candidate_occupancy(this.verdict.support, self.games, this.sets)
            return verification_refinements(occupancy, this.sets, self.model, rule=self.rule, room=room)
        return self._plan(this, this.bound, room, forecast_last=False)[0]  # where ε̄ is loosest

    def _refine(self, extra: dict[tuple[int, int], int]) -> None:
        """M̃ with the extra draws, and its punishment games."""
        self.final = self.current = None
        with self.sampler.phase("estimation"):
            self.model = refine(self.sampler, self.model, extra, rule=self.rule, max_states=self.max_states)
        del self.games
        self.games = PunishmentGames.solve(self.model, self.machines, self.solver, self.sampler.report)
