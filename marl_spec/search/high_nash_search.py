"""HIGHNASHSEARCH (Alg. 3): validate → estimate → candidates → verify → certify → result.

By default (planned candidates, adaptive estimation, ``sample_budget="certify"``):

    M̃ ← BFS-ESTIMATE(M) with 50 draws per pair                  # Alg. 5, search.estimation.adaptive
    repeat (rounds):
        V^⊤_j ← min-max value iteration on M̃ × ℛ_j, for every j    # punishment games
        π ← the best planned candidate on M̃ (planner)             # keeps every deviation unprofitable
        verify π (Alg. 6), build π ⋈ τ (PUNSTRAT), bound ε̄ from the samples (certificate)
        stop if ε̄ ≤ ε (PAC-certified) or the budget is spent; else sample where ε̄ is loosest
    verify the candidates on the final M̃ (the refined one first); return π ⋈ τ with its ε̄

With ``candidates="paths"`` it is the thesis' algorithm: PRIORITIZEDENUMERATION (Alg. 4) for path
policies, one BFS-ESTIMATE with the published K = 2000 (``search.estimation.fixed``), then the
candidates in welfare order through VERIFYNASH; ε̄ is computed for the accepted one.
``sample_budget="verify"`` is the cheap mode of adaptive estimation: only what verification on M̃
needs, and a verdict of "not certified" unless ε̄ happens to reach ε.

With ``model="exact"`` the game's ``transition_distribution`` replaces the samples: M̃ = M (BFS over
the true model), the same candidates are planned and verified on it, no simulator step is taken,
and ε̄ is the exact ε_min of π ⋈ τ (verdict "exact ε-Nash equilibrium").
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..certificate.certify import Certificate, certify, exact_verdict, verdict_of
from ..certificate.confidence import confidence_sets
from ..certificate.forecast import forecast_samples
from ..certificate.support_problem import robust_problem_of
from ..evaluation.result import Evaluation
from ..graph.abstract import abstract_graph
from ..jsonio import to_jsonable
from ..learning.config import QLearningConfig
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import certified_delta, pac_samples_per_pair
from ..markov.protocols import game_default
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.nash_policy import NashPolicy
from ..nash.punishment import PunishmentGames
from ..rng import as_generator
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import reward_machine
from ..types import AgentID, ProgressCallback
from ..validation import check_callback, check_seed, check_specs_on_state
from .candidates import Candidate, CandidateContext, CandidateSource, merge_candidates
from .config import SearchConfig, resolved_sample_budget, validate_search_arguments
from .estimation.choice import estimator_of
from .estimation.rule import AdaptiveRule
from .estimation.stage import Estimate
from .planner import PlannedCandidates, PlannerConfig
from .prioritized_enumeration import PathCandidates
from .result import SearchResult
from .verify import CandidateVerdict, punishment_strategy, verify_candidate, verify_nash

__all__ = [
    "high_nash_search", "search_config", "search_context", "Proposals", "Outcome", "certified_outcome",
    "search_result", "recorded_config", "default_sources", "rank_on_model", "algorithm_name", "exact_certificate",
    "exact_evaluation",
]

logger = logging.getLogger(__name__)


def high_nash_search(
    game: Any,
    specs: Mapping[AgentID, Spec],
    config: SearchConfig | None = None,
    *,
    seed: int | None = 0,
    sources: Sequence[CandidateSource] | None = None,
    on_progress: ProgressCallback | None = None,
    **overrides: Any,
) -> SearchResult:
    """Find a high-welfare ε-Nash equilibrium with punishment strategies (Alg. 3).

    By default the candidates are planned on M̃ (``search.planner``), M̃ is estimated adaptively
    until the best candidate's ε̄ ≤ ε where that is in reach (``search.estimation.adaptive``), and
    the result carries π ⋈ τ with its certificate ε̄ (``marl_spec.certificate``).

    Args:
        game: a game following the protocol (``marl_spec.markov.protocols``), with ``restore``.
        specs: one SPECTRL spec per agent (exactly the game's ``possible_agents``).
        config: every setting of the run (``SearchConfig``; default: its defaults). ``edge_steps``
            None (the default) is the game's ``default_edge_steps`` if it has one.
        seed: the one seed every random choice flows from.
        sources: the candidate sources (``search.candidates.CandidateSource``), in tie-break
            order; default: those ``config.candidates`` names, the planner's with ``config.planner``.
        on_progress: called with (phase, done, total).
        **overrides: ``SearchConfig`` fields that replace the config's (``epsilon=0.1``,
            ``candidates="paths"``, ``samples_per_pair=200``, ``model="exact"``, …; ``estimation``
            may be an ``AdaptiveRule`` or a mapping of its fields, as a record keeps it, and
            ``planner`` a ``PlannerConfig`` or a mapping of its fields).

    Notes:
        Joint action 0 (every agent's action 0) is the default action of the learned edge
        policies: it is played in states Q-learning never visited, and ties in the Q-table go
        to it. The game is left in an arbitrary state afterwards; reset it before using it.

    Returns:
        A ``SearchResult`` with the config recorded whole; ``found`` is False (with the best
        candidate's numbers) if no candidate passes.

    Raises:
        TypeError: an override that is no ``SearchConfig`` field (the message lists them), or a
            config that is no ``SearchConfig``.
        ValueError: invalid ε, δ, p, settings, or specs that do not match the game's agents.
        GameCapabilityError: the game lacks ``snapshot``/``restore`` or a needed attribute (for
            ``model="exact"``: ``transition_distribution``).
        StateBudgetExceeded: BFS-ESTIMATE found more than ``max_states`` states.
    """
    config = search_config(game, config, overrides)
    validate_search_arguments(game, specs, config, sources=sources)
    check_seed(seed)
    check_callback("on_progress", on_progress)
    config = dataclasses.replace(config, sample_budget=resolved_sample_budget(config))
    estimator = estimator_of(config)
    named = sources is None
    sources = list(sources) if sources is not None else default_sources(config.candidates, config.planner)
    clock = _Clock.start(sources)
    context = search_context(game, specs, config, seed, on_progress)
    proposals = Proposals(context, sources)  # Alg. 4: the sources that need no model run first
    estimate = estimator.estimate(context, proposals)  # Alg. 5
    context = dataclasses.replace(context, punishment=estimate.punishment)
    candidates = proposals.on_model(context, estimate)
    verdicts = verify_nash(  # Alg. 6
        candidates, estimate.punishment, epsilon=config.epsilon, delta=config.delta,
        max_candidates=config.max_candidates, on_progress=on_progress, known=estimate.verdict,
    )
    outcome = certified_outcome(verdicts, estimate, config, context)  # PUNSTRAT and ε̄
    return search_result(game, context, sources, estimate, candidates, verdicts, outcome, clock,
                         algorithm=algorithm_name(config.candidates, config.model) if named else "high-nash", seed=seed)


def search_config(game: Any, config: SearchConfig | None, overrides: Mapping[str, Any]) -> SearchConfig:
    """The run's settings: ``config`` (default ``SearchConfig()``) with ``overrides`` applied, an
    ``estimation`` mapping read as an ``AdaptiveRule`` and a ``planner`` mapping as a
    ``PlannerConfig``, ``edge_steps`` None replaced by the game's ``default_edge_steps`` (else
    ``QLearningConfig``'s) and the planner's ``margin_fraction`` None by the one of the model
    (``PlannerConfig.fraction_on``: 1.0 for ``model="exact"``, else 0.5), so the record says what ran.

    Raises:
        TypeError: an override that is no ``SearchConfig`` field, an unknown ``estimation`` or
            ``planner`` setting, or a config that is no ``SearchConfig``.
    """
    if config is None:
        config = SearchConfig()
    elif not isinstance(config, SearchConfig):
        raise TypeError(f"config must be a SearchConfig, got {type(config).__name__}")
    fields = sorted(f.name for f in dataclasses.fields(SearchConfig))
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise TypeError(f"unknown option(s) {unknown}; valid: {fields}")
    changes = dict(overrides)
    for name, kind in (("estimation", AdaptiveRule), ("planner", PlannerConfig)):
        if isinstance(changes.get(name), Mapping):  # as a record keeps it
            changes[name] = _settings_of(kind, name, changes[name])
    config = dataclasses.replace(config, **changes)
    if config.edge_steps is None:
        edge_steps = int(game_default(game, "default_edge_steps", QLearningConfig.edge_steps))
        config = dataclasses.replace(config, edge_steps=edge_steps)
    if isinstance(config.planner, PlannerConfig) and config.planner.margin_fraction is None:
        fraction = config.planner.fraction_on(config.model == "exact")
        config = dataclasses.replace(config, planner=dataclasses.replace(config.planner, margin_fraction=fraction))
    return config


def search_context(
    game: Any, specs: Mapping[AgentID, Spec], config: SearchConfig, seed: Any, on_progress: ProgressCallback | None
) -> CandidateContext:
    """The run's sampler (its one generator from ``seed``), the specs in the game's agent order, their
    abstract graphs and reward machines, and the run's zero-sum solver; no model yet."""
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, who="HIGHNASHSEARCH", on_progress=on_progress)
    agents = tuple(sampler.agents)
    check_specs_on_state(specs, sampler.initial_state)
    ordered = {a: specs[a] for a in agents}
    return CandidateContext(
        sampler=sampler, rng=rng, agents=agents, specs=ordered,
        graphs={a: abstract_graph(s) for a, s in ordered.items()},
        machines=tuple(reward_machine(ordered[a]) for a in agents), horizon=int(game.horizon), config=config,
        on_progress=on_progress, solver=ZeroSumSolver(),
    )


class Proposals:
    """The candidates of a run's sources: those that need no model, found when this is built
    (Alg. 4), and on a model the best of all (what adaptive estimation refines for)."""

    def __init__(self, context: CandidateContext, sources: Sequence[CandidateSource]) -> None:
        self.context, self.sources = context, list(sources)
        self.found = {i: src.candidates(context) for i, src in enumerate(self.sources) if not src.needs_model}

    @property
    def memory_states(self) -> int:
        """|M|: the largest memory bound of the candidates found before the model (1 if none)."""
        return max((c.memory_bound for cands in self.found.values() for c in cands), default=1)

    def __call__(self, punishment: PunishmentGames) -> Candidate | None:
        """The best candidate of every source on the model of ``punishment`` (None: none)."""
        ctx = dataclasses.replace(self.context, punishment=punishment)
        lists = [src.candidates(ctx) for src in self.sources if src.needs_model] + list(self.found.values())
        best = merge_candidates(lists)
        return best[0] if best else None

    def on_model(self, context: CandidateContext, estimate: Estimate) -> list[Candidate]:
        """Every source's candidates on the final M̃, in verification order: by welfare (ranked on M̃
        when a source's candidates pass there by construction), the estimate's incumbent first."""
        found = self.found | {i: src.candidates(context) for i, src in enumerate(self.sources) if src.needs_model}
        lists = [found[i] for i in range(len(self.sources))]
        if any(src.accepted_on_model for src in self.sources) and not all(src.needs_model for src in self.sources):
            lists = rank_on_model(lists, self.sources, estimate.punishment, context.config)
        candidates = merge_candidates(lists)
        if estimate.incumbent is not None:  # the candidate adaptive estimation sampled for comes first
            candidates = [estimate.incumbent] + [c for c in candidates if c is not estimate.incumbent]
        return candidates


@dataclass(frozen=True)
class Outcome:
    """What the verification and the certificate gave.

    Attributes:
        accepted: the accepted verdict (None: no candidate passed).
        best: the accepted verdict, else the first one tried (None: no candidate at all).
        policy: π ⋈ τ of the accepted candidate (the one the certificate is of).
        certificate: ε̄ of π ⋈ τ from the samples (None on the true model or without ``certify``).
        exact: J_j, dev_j and ε_min on the true model (``model="exact"`` only).
        delta_bound: the δ the run's K certifies by Thm. 6.10 (0 on the true model).
        a_priori: K of Alg. 5, line 2, for the requested δ (None on the true model).
        verdict: "PAC-certified", "not certified: …", "exact ε-Nash equilibrium", ….
    """

    accepted: CandidateVerdict | None
    best: CandidateVerdict | None
    policy: NashPolicy | None
    certificate: Certificate | None
    exact: Evaluation | None
    delta_bound: float
    a_priori: int | None
    verdict: str


def certified_outcome(
    verdicts: Sequence[CandidateVerdict], estimate: Estimate, config: SearchConfig, context: CandidateContext
) -> Outcome:
    """PUNSTRAT for the accepted candidate and its ε̄: the estimate's certificate when its
    incumbent won (with the policy it is of), else one from the estimation samples; on the true
    model, the exact ε_min."""
    model = estimate.model
    accepted = verdicts[-1] if verdicts and verdicts[-1].accepted else None
    best = accepted if accepted is not None else (verdicts[0] if verdicts else None)
    policy = punishment_strategy(accepted, estimate.punishment) if accepted is not None else None
    sizes = {  # |S̃|, |M|, |Q|, H and |A| of Alg. 5, line 2
        "p": config.p, "num_states": model.num_states, "rm_states": max(rm.size for rm in context.machines),
        "horizon": context.horizon, "memory_states": max(verdicts[-1].memory_states if verdicts else 1, 1),
        "joint_actions": model.num_joint_actions,
    }
    if model.exact:
        exact = exact_evaluation(accepted, context.agents)
        verdict = exact_verdict(_bound(exact, None), config.epsilon, accepted=accepted is not None)
        return Outcome(accepted, best, policy, None, exact, 0.0, None, verdict)
    certificate = None
    if policy is not None and config.certify:
        # the last round's ε̄ is that of π ⋈ τ when its candidate won (its τ may be the robust one)
        if estimate.certificate is not None and accepted is not None and accepted.candidate is estimate.incumbent:
            policy = estimate.policy if estimate.policy is not None else policy
            certificate = estimate.certificate
        elif accepted is not None:
            policy, certificate = _certificate(accepted, estimate, policy, config)
    verdict = verdict_of(certificate, config.epsilon, accepted=accepted is not None,
                         samples_needed=_samples_needed(certificate, model, config))
    return Outcome(
        accepted, best, policy, certificate, None, certified_delta(samples_per_pair=estimate.samples_per_pair, **sizes),
        pac_samples_per_pair(delta=config.delta, **sizes), verdict,  # Alg. 5, line 2
    )


def search_result(
    game: Any, context: CandidateContext, sources: Sequence[CandidateSource], estimate: Estimate,
    candidates: Sequence[Candidate], verdicts: Sequence[CandidateVerdict], outcome: Outcome, clock: _Clock, *,
    algorithm: str, seed: Any,
) -> SearchResult:
    """The run's record: the outcome's numbers, the samples per phase, the config whole and the stats."""
    agents, best, punishment, model = context.agents, outcome.best, estimate.punishment, estimate.model
    solver = context.solver
    rounds = estimate.rounds_json()
    return SearchResult(
        algorithm=algorithm,
        found=outcome.accepted is not None,
        policy=outcome.policy,
        welfare=best.welfare if best is not None else 0.0,
        scores={str(a): float(v) for a, v in zip(agents, best.scores)} if best is not None else {},
        scores_mc={str(a): float(v) for a, v in best.candidate.scores.items()} if best is not None else {},
        deviations={str(a): float(v) for a, v in zip(agents, best.deviations)} if best is not None else {},
        candidates=[v.record(agents, rank) for rank, v in enumerate(verdicts)],
        samples=context.sampler.counts("enumeration", "estimation", "evaluation"),
        wall_time=time.perf_counter() - clock.wall,
        cpu_time=time.process_time() - clock.cpu,
        verdict=outcome.verdict,
        epsilon_bound=_bound(outcome.exact, outcome.certificate),
        certificate=(exact_certificate(outcome.exact) if outcome.exact is not None
                     else outcome.certificate.to_json() if outcome.certificate is not None else None),
        certified_delta=outcome.delta_bound,
        a_priori_samples_per_pair=outcome.a_priori,
        requested_delta=context.config.delta,
        samples_per_pair=estimate.samples_per_pair,
        punishments_pure=outcome.policy.all_pure if outcome.policy is not None else None,
        config=recorded_config(context.config),
        seed=seed if isinstance(seed, int) else None,
        stats={
            "model_states": model.num_states,
            "joint_actions": model.num_joint_actions,
            "candidates_enumerated": len(candidates),
            "stage_games": sum(t.stage_games for t in punishment.deviated_values),
            "non_saddle_stage_games": sum(t.non_saddle for t in punishment.deviated_values),
            "distinct_games_solved": solver.solved if solver is not None else 0,
            "solver_methods": dict(solver.by_method) if solver is not None else {},
            "reward_machine_states": {str(a): rm.size for a, rm in zip(agents, context.machines)},
            "warnings": [*estimate.warnings, *_warnings(verdicts)],
            "candidate_sources": [src.name for src in sources],
            "planner_seconds": sum(float(src.seconds) - s0 for src, s0 in zip(sources, clock.source_seconds)),
            **({"adaptive_estimation": rounds} if rounds else {}),
        },
        specs={str(a): str(s) for a, s in context.specs.items()},
        game=str(getattr(game, "metadata", {}).get("name", type(game).__name__)),
    )


def recorded_config(config: SearchConfig) -> dict[str, Any]:
    """``config`` whole as a record keeps it: plain JSON values, a nested setting's tuple as a list
    (``planner.levels``), so a result in memory holds what its file holds."""
    return {
        name: {k: to_jsonable(v) for k, v in value.items()} if isinstance(value, dict) else to_jsonable(value)
        for name, value in dataclasses.asdict(config).items()
    }


@dataclass(frozen=True)
class _Clock:
    """Wall and CPU time at the start of the run, and each source's ``seconds`` then (a source given
    to several searches counts on: each records what it added)."""

    wall: float
    cpu: float
    source_seconds: tuple[float, ...]

    @classmethod
    def start(cls, sources: Sequence[CandidateSource]) -> _Clock:
        return cls(time.perf_counter(), time.process_time(), tuple(float(src.seconds) for src in sources))


ALGORITHM_NAMES = {"paths": "high-nash", "planned": "high-nash-planned", "both": "high-nash-both"}
"""The harness' name of HIGHNASHSEARCH with each candidate source."""

EXACT_ALGORITHM = "high-nash-exact"
"""The harness' name of HIGHNASHSEARCH with planned candidates on the true model (``model="exact"``)."""


def algorithm_name(candidates: str, model: str = "sampled") -> str:
    """The harness' name of HIGHNASHSEARCH with ``candidates`` on ``model`` ("sampled" or "exact")."""
    if model == "exact" and candidates == "planned":
        return EXACT_ALGORITHM
    return ALGORITHM_NAMES.get(candidates, "high-nash")


def exact_certificate(evaluation: Evaluation) -> dict[str, Any]:
    """What ``model="exact"`` reports for the certificate: ε_min of π ⋈ τ on the true model and, per
    agent, J_j, its best deviation's value and the gain (no samples, no failure probability)."""
    agents = {
        a: {"J": j, "deviation": evaluation.best_response[a], "gain": evaluation.best_response[a] - j}
        for a, j in evaluation.scores.items()
    }
    return {"method": "exact", "epsilon_min": evaluation.epsilon_min, "agents": agents, "samples": 0}


def _bound(exact: Evaluation | None, certificate: Certificate | None) -> float | None:
    """ε̄: the exact ε_min on the true model, else the certificate's bound, else None."""
    if exact is not None:
        return exact.epsilon_min
    return certificate.epsilon_bound if certificate is not None else None


def exact_evaluation(accepted: CandidateVerdict | None, agents: Sequence[AgentID]) -> Evaluation | None:
    """J_j, dev_j and ε_min = max(0, max_j (dev_j − J_j)) of π ⋈ τ from VERIFYNASH on the true model
    (None when nothing was accepted). On M, dev_j is j's best-response value against π ⋈ τ (Thm. 6.8),
    so this is ``evaluation.exact_scores``' ε_min without a second dynamic programme."""
    if accepted is None:
        return None
    scores = {str(a): float(v) for a, v in zip(agents, accepted.scores)}
    deviations = {str(a): float(v) for a, v in zip(agents, accepted.deviations)}
    return Evaluation.of(scores, deviations, "exact")


def default_sources(candidates: str, planner: PlannerConfig | None = None) -> list[CandidateSource]:
    """The candidate sources that ``SearchConfig.candidates`` names, the planner's with ``planner``
    (``SearchConfig.planner``; None: ``PlannerConfig()``, whose ``margin_fraction`` follows the model)."""
    planned = PlannedCandidates(planner)
    if candidates == "paths":
        return [PathCandidates()]
    if candidates == "planned":
        return [planned]
    return [PathCandidates(), planned]


RANKING_WINDOW = 0.1
"""Path candidates whose Monte-Carlo welfare is this far below the best planned welfare are not
re-ranked on M̃: they would come after a planned candidate, which passes VERIFYNASH on M̃ by
construction, so they would never be tried."""


def rank_on_model(
    lists: Sequence[Sequence[Candidate]], sources: Sequence[CandidateSource], punishment: PunishmentGames,
    config: SearchConfig,
) -> list[list[Candidate]]:
    """Give every candidate its welfare on M̃ as its ordering key (``"both"``: one scale for all).

    Model sources already estimate on M̃; the others' estimates (Monte Carlo) are replaced by Ĵ on M̃,
    for the candidates within ``RANKING_WINDOW`` of the best welfare of a source whose candidates
    pass on M̃ by construction (``accepted_on_model``).
    """
    best_planned = max(
        (c.welfare for src, cands in zip(sources, lists) if src.accepted_on_model for c in cands),
        default=None,
    )
    out: list[list[Candidate]] = []
    for src, cands in zip(sources, lists):
        if src.needs_model:
            out.append(list(cands))
            continue
        kept = []
        for c in cands:
            if best_planned is not None and c.welfare < best_planned - RANKING_WINDOW:
                continue
            v = verify_candidate(c, punishment, epsilon=config.epsilon, delta=config.delta)
            kept.append(dataclasses.replace(c, welfare=v.welfare, record={**c.record, "welfare_mc": c.welfare}))
        kept.sort(key=lambda c: -c.welfare)
        out.append([dataclasses.replace(c, rank=r) for r, c in enumerate(kept)])
    return out


def _certificate(
    accepted: CandidateVerdict, estimate: Estimate, policy: NashPolicy, config: SearchConfig
) -> tuple[NashPolicy, Certificate | None]:
    """π ⋈ τ and its ε̄ from the estimation samples (None when they kept no held-out draws), the sets
    built as the estimation built them; the robust DP's graph listed from the accepted candidate's
    support graph (``certificate.support_problem``). Where the sets have composed cells, τ is
    rebuilt to cover the ⊤ states they lead to (``verify.nash_policy_of``)."""
    model = estimate.model
    if model.heldout_next is None:
        return policy, None
    if estimate.sets_of is not None:
        sets = estimate.sets_of(model)
    else:
        sets = confidence_sets(model, config.p, max_pairs=config.max_states * model.num_joint_actions)
    if sets.observed is not None:
        policy = punishment_strategy(accepted, estimate.punishment, sets)
    problem = robust_problem_of(accepted.support, estimate.punishment, sets, policy)
    return policy, certify(model, policy, estimate.punishment.machines, p=config.p, sets=sets, problem=problem,
                           weights=False)  # no sampling follows


def _settings_of(kind: type[Any], name: str, fields: Mapping[str, Any]) -> Any:
    """The settings ``kind`` (``AdaptiveRule``, ``PlannerConfig``) of ``SearchConfig.<name>`` from their
    fields (a record's ``config``, where a tuple became a list), naming any unknown one."""
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise TypeError(f"{name} has no setting(s) {unknown}; its settings: {sorted(known)}")
    return kind(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})


def _samples_needed(certificate: Certificate | None, model: EmpiricalGame, config: SearchConfig) -> int | None:
    """The estimation samples ε̄'s own formula projects for reaching ε (``certificate.forecast``), or None."""
    if certificate is None:
        return None
    forecast = forecast_samples(
        certificate.epsilon_bound, heldout_samples=certificate.heldout_samples, pairs=certificate.pairs,
        p=certificate.p,
        max_pairs=config.max_states * model.num_joint_actions, levels=max(len(model.levels), 1), epsilon=config.epsilon,
    )
    return None if forecast is None else forecast.total_rest


def _warnings(verdicts: Sequence[CandidateVerdict]) -> list[str]:
    """A warning when only the empty coalition B = ∅ passed and no learned edge ever succeeded."""
    if not verdicts or not verdicts[-1].accepted or verdicts[-1].candidate.record.get("active", True):
        return []
    tried = [v.candidate.record for v in verdicts if v.candidate.record.get("active")]
    if any(any(s > 0 for s in rec.get("edge_success", []) or [0]) for rec in tried):
        return []
    message = (
        "only the empty coalition (B = ∅, welfare 0) passed and no learned edge ever succeeded: the edge "
        "policies learned nothing — raise edge_steps, check the specs' predicates, or make action 0 a sensible default"
    )
    logger.warning(message)
    return [message]
