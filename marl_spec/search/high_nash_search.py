"""HIGHNASHSEARCH (Alg. 3): candidates, BFS-ESTIMATE, VERIFYNASH, PUNSTRAT, and the certificate.

By default (planned candidates, ``samples_per_pair="adaptive"``, ``sample_budget="certify"``):

    M̃ ← BFS-ESTIMATE(M) with 50 draws per pair                  # Alg. 5, adaptive_estimation
    repeat (rounds):
        V^⊤_j ← min-max value iteration on M̃ × ℛ_j, for every j    # punishment games
        π ← the best planned candidate on M̃ (planner)             # keeps every deviation unprofitable
        verify π (Alg. 6), build π ⋈ τ (PUNSTRAT), bound ε̄ from the samples (certificate)
        stop if ε̄ ≤ ε (PAC-certified) or the budget is spent; else sample where ε̄ is loosest
    verify the candidates on the final M̃ (the refined one first); return π ⋈ τ with its ε̄

With ``candidates="paths"`` it is the thesis' algorithm: PRIORITIZEDENUMERATION (Alg. 4) for path
policies, one BFS-ESTIMATE with the published K = 2000, then the candidates in welfare order
through VERIFYNASH; ε̄ is computed for the accepted one. ``sample_budget="verify"`` is the cheap
mode of adaptive estimation: only what verification on M̃ needs, and a verdict of "not certified"
unless ε̄ happens to reach ε.

With ``model="exact"`` the game's ``transition_distribution`` replaces the samples: M̃ = M (BFS over
the true model), the same candidates are planned and verified on it, no simulator step is taken,
and ε̄ is the exact ε_min of π ⋈ τ (verdict "exact ε-Nash equilibrium").
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..certificate.certify import Certificate, certify, exact_verdict, verdict_of
from ..certificate.confidence import ConfidenceSets, confidence_sets
from ..certificate.forecast import forecast_samples
from ..evaluation.result import Evaluation
from ..graph.abstract import abstract_graph
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate, certified_delta, exact_model, pac_samples_per_pair
from ..markov.protocols import game_default
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.punishment import PunishmentGames
from ..rng import as_generator
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import reward_machine
from ..types import AgentID, ProgressCallback
from ..validation import check_callback, check_seed, check_specs_on_state
from .adaptive_estimation import estimate_adaptively, report_json
from .adaptive_rule import AdaptiveRule
from .candidates import Candidate, CandidateContext, CandidateSource, merge_candidates
from .config import SearchConfig, resolved_sample_budget, resolved_samples_per_pair, validate_search_arguments
from .planner import PlannedCandidates, PlannerConfig
from .prioritized_enumeration import PathCandidates
from .result import SearchResult
from .robust_join import robust_problem_of
from .verify import CandidateVerdict, punishment_strategy, verify_candidate, verify_nash

__all__ = [
    "high_nash_search", "estimate_model", "default_sources", "rank_on_model", "algorithm_name", "exact_certificate",
    "exact_evaluation",
]

logger = logging.getLogger(__name__)


def high_nash_search(
    game: Any,
    specs: Mapping[AgentID, Spec],
    *,
    epsilon: float = SearchConfig.epsilon,
    delta: float = SearchConfig.delta,
    p: float = SearchConfig.p,
    seed: int | None = 0,
    edge_steps: int | None = None,
    rollouts: int = SearchConfig.rollouts,
    samples_per_pair: int | str | None = None,
    candidates: str = SearchConfig.candidates,
    on_progress: ProgressCallback | None = None,
    sources: Sequence[CandidateSource] | None = None,
    **options: Any,
) -> SearchResult:
    """Find a high-welfare ε-Nash equilibrium with punishment strategies (Alg. 3).

    Args:
        game: a game following the protocol (``marl_spec.markov.protocols``), with ``restore``.
        specs: one SPECTRL spec per agent (exactly the game's ``possible_agents``).
        epsilon: Nash factor, 0 < ε ≤ 1.
        delta: precision δ, 0 < δ < ε; a candidate is accepted when dev_j ≤ Ĵ_j + ε − δ.
        p: failure probability, 0 < p ≤ 1 (used by ``samples_per_pair="pac"`` and the certificate).
        seed: the one seed every random choice flows from.
        edge_steps: Q-learning steps per product edge (default: the game's ``default_edge_steps``
            if it has one, else ``SearchConfig.edge_steps``).
        rollouts: rollouts per edge-success and per welfare estimate.
        samples_per_pair: K of BFS-ESTIMATE, ``"pac"`` (Alg. 5, line 2: astronomically large for
            any real game — e.g. > 10¹² for Intersection φ1 — and refused beyond ``max_pac_samples``),
            or ``"adaptive"`` (``search.adaptive_estimation``: 50 per pair, then more where the
            best candidate's values depend on M̃, as ``sample_budget`` allows). Default:
            2000 (the published K) for ``candidates="paths"``, ``"adaptive"`` otherwise.
        candidates: ``"paths"`` — PRIORITIZEDENUMERATION (Alg. 4), the reproduction; ``"planned"`` —
            joint policies planned on M̃ × ℛ⃗ that keep every deviation unprofitable
            (``search.planner``; no Q-learning, no rollouts: its only samples are BFS-ESTIMATE's);
            ``"both"`` — the two lists merged by welfare on M̃. Verification is Alg. 6 for all.
        on_progress: called with (phase, done, total).
        sources: the candidate sources (``search.candidates.CandidateSource``), in tie-break
            order; default: those ``candidates`` names.
        **options: further ``SearchConfig`` fields (``sample_budget``: ``"certify"`` (the default:
            sample until ε̄ ≤ ε where in reach), ``"verify"`` (the cheap mode: enough samples for
            VERIFYNASH on M̃, no guarantee on the real game) or a number of samples;
            ``model``: ``"sampled"`` (the default) or ``"exact"`` (plan and verify on the true model
            from ``transition_distribution``: 0 samples, exact welfare and ε_min); ``episode_cap``,
            ``exploration``, ``max_states``, …).

    Notes:
        Joint action 0 (every agent's action 0) is the default action of the learned edge
        policies: it is played in states Q-learning never visited, and ties in the Q-table go
        to it. The game is left in an arbitrary state afterwards; reset it before using it.

    Returns:
        A ``SearchResult``; ``found`` is False (with the best candidate's numbers) if no candidate passes.

    Raises:
        ValueError: invalid ε, δ, p, settings, or specs that do not match the game's agents.
        GameCapabilityError: the game lacks ``snapshot``/``restore`` or a needed attribute (for
            ``model="exact"``: ``transition_distribution``).
        StateBudgetExceeded: BFS-ESTIMATE found more than ``max_states`` states.
    """
    if edge_steps is None:
        edge_steps = int(game_default(game, "default_edge_steps", SearchConfig.edge_steps))
    if isinstance(options.get("estimation"), Mapping):  # as a record keeps it
        options["estimation"] = _rule_of(options["estimation"])
    unknown = set(options) - set(SearchConfig.__dataclass_fields__)
    if unknown:
        raise TypeError(f"unknown option(s) {sorted(unknown)}; valid: {sorted(SearchConfig.__dataclass_fields__)}")
    config = SearchConfig(
        epsilon=epsilon, delta=delta, p=p, edge_steps=edge_steps, rollouts=rollouts,
        samples_per_pair=samples_per_pair, candidates=candidates, **options,
    )
    validate_search_arguments(game, specs, config, sources=sources)
    config = dataclasses.replace(config, sample_budget=resolved_sample_budget(config))
    check_seed(seed)
    check_callback("on_progress", on_progress)
    sources_named = sources is None
    sources = list(sources) if sources is not None else default_sources(config.candidates, config.model)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, who="HIGHNASHSEARCH", on_progress=on_progress)
    agents = tuple(sampler.agents)
    check_specs_on_state(specs, sampler.initial_state)
    specs = {a: specs[a] for a in agents}
    machines = tuple(reward_machine(specs[a]) for a in agents)
    context = CandidateContext(
        sampler=sampler, rng=rng, agents=agents, specs=specs, graphs={a: abstract_graph(s) for a, s in specs.items()},
        machines=machines, horizon=int(game.horizon), config=config, on_progress=on_progress,
    )
    found = {i: src.candidates(context) for i, src in enumerate(sources) if not src.needs_model}  # Alg. 4
    max_memory = max((c.memory_bound for cands in found.values() for c in cands), default=1)
    q_max = max(rm.size for rm in machines)
    solver = ZeroSumSolver()
    k = resolved_samples_per_pair(config)
    rounds: list[dict[str, Any]] = []
    refined: Candidate | None = None
    refined_cert: Certificate | None = None
    refined_verdict: CandidateVerdict | None = None
    refined_policy = None  # π ⋈ τ that refined_cert is of
    sets_of = None  # how the certificate's sets are built (adaptive estimation: as its rounds built them)
    estimate_warnings: tuple[str, ...] = ()
    if k == "adaptive":
        def propose(g: PunishmentGames) -> Any:
            ctx = dataclasses.replace(context, punishment=g, solver=solver)
            lists = [src.candidates(ctx) for src in sources if src.needs_model] + list(found.values())
            best = merge_candidates(lists)
            return best[0] if best else None

        estimate = estimate_adaptively(  # Alg. 5, sampled where ε̄ needs it
            sampler, machines, propose, horizon=context.horizon, epsilon=config.epsilon, delta=config.delta, p=config.p,
            max_states=config.max_states, solver=solver, rule=config.estimation, budget=config.sample_budget,
        )
        games, reports, refined, refined_cert = estimate.games, estimate.reports, estimate.candidate, estimate.certificate
        refined_verdict, sets_of, estimate_warnings = estimate.verdict, estimate.sets_of, estimate.warnings
        refined_policy = estimate.policy
        model, k, rounds = games.model, config.estimation.base, report_json(reports)
    else:
        model, k = estimate_model(sampler, config, context.horizon, memory_states=max_memory, rm_states=q_max)  # Alg. 5
        games = PunishmentGames.solve(model, machines, solver, sampler.report)
    context = dataclasses.replace(context, punishment=games, solver=solver)
    found |= {i: src.candidates(context) for i, src in enumerate(sources) if src.needs_model}
    lists = [found[i] for i in range(len(sources))]
    if any(getattr(src, "accepted_on_model", False) for src in sources) and not all(src.needs_model for src in sources):
        lists = rank_on_model(lists, sources, games, config)
    candidates = merge_candidates(lists)
    if refined is not None:  # the candidate adaptive estimation sampled for comes first
        candidates = [refined] + [c for c in candidates if c is not refined]
    verdicts = verify_nash(  # Alg. 6
        candidates, games, epsilon=config.epsilon, delta=config.delta, max_candidates=config.max_candidates,
        on_progress=on_progress, known=refined_verdict,
    )
    accepted = verdicts[-1] if verdicts and verdicts[-1].accepted else None
    best = accepted if accepted is not None else (verdicts[0] if verdicts else None)
    policy = punishment_strategy(accepted, games) if accepted is not None else None
    sizes = dict(
        p=config.p, num_states=model.num_states, rm_states=q_max, horizon=context.horizon,
        memory_states=max(verdicts[-1].memory_states if verdicts else 1, 1), joint_actions=model.num_joint_actions,
    )
    exact = exact_evaluation(accepted, agents) if model.exact else None
    cert = 0.0 if model.exact else certified_delta(samples_per_pair=k, **sizes)
    a_priori = None if model.exact else pac_samples_per_pair(delta=config.delta, **sizes)  # Alg. 5, line 2
    certificate = None
    if policy is not None and config.certify and not model.exact:  # the last round's ε̄ is that of π ⋈ τ when its candidate won
        reuse = refined_cert is not None and accepted is not None and accepted.candidate is refined
        if reuse and refined_policy is not None:  # the policy the certificate is of (its τ may be the robust one)
            policy = refined_policy
        certificate = refined_cert if reuse else _certificate(accepted, games, policy, config, sets_of)
    if model.exact:
        verdict = exact_verdict(_bound(exact, None), config.epsilon, accepted=accepted is not None)
    else:
        verdict = verdict_of(
            certificate, config.epsilon, accepted=accepted is not None, samples_needed=_samples_needed(certificate, model, config),
        )
    return SearchResult(
        algorithm=algorithm_name(config.candidates, config.model) if sources_named else "high-nash",
        found=accepted is not None,
        policy=policy,
        welfare=best.welfare if best is not None else 0.0,
        scores={str(a): float(v) for a, v in zip(agents, best.scores)} if best is not None else {},
        scores_mc={str(a): float(v) for a, v in best.candidate.scores.items()} if best is not None else {},
        deviations={str(a): float(v) for a, v in zip(agents, best.deviations)} if best is not None else {},
        candidates=[v.record(agents, rank) for rank, v in enumerate(verdicts)],
        samples=sampler.counts("enumeration", "estimation", "evaluation"),
        wall_time=time.perf_counter() - wall0,
        cpu_time=time.process_time() - cpu0,
        verdict=verdict,
        epsilon_bound=_bound(exact, certificate),
        certificate=exact_certificate(exact) if exact is not None else certificate.to_json() if certificate is not None else None,
        certified_delta=cert,
        a_priori_samples_per_pair=a_priori,
        requested_delta=config.delta,
        samples_per_pair=k,
        punishments_pure=policy.all_pure if policy is not None else None,
        config=dataclasses.asdict(config),
        seed=seed if isinstance(seed, int) else None,
        stats={
            "model_states": model.num_states,
            "joint_actions": model.num_joint_actions,
            "candidates_enumerated": len(candidates),
            "stage_games": sum(t.stage_games for t in games.tops),
            "non_saddle_stage_games": sum(t.non_saddle for t in games.tops),
            "distinct_games_solved": solver.solved,
            "solver_methods": dict(solver.by_method),
            "reward_machine_states": {str(a): rm.size for a, rm in zip(agents, machines)},
            "warnings": [*estimate_warnings, *_warnings(verdicts)],
            "candidate_sources": [src.name for src in sources],
            "planner_seconds": sum(float(getattr(src, "seconds", 0.0)) for src in sources),
            **({"adaptive_estimation": rounds} if rounds else {}),
        },
        specs={str(a): str(s) for a, s in specs.items()},
        game=str(getattr(game, "metadata", {}).get("name", type(game).__name__)),
    )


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


EXACT_PLANNER = PlannerConfig(margin_fraction=1.0)
"""The planner on the true model: its constraints use the whole ε − δ, since no estimation error of
M̃ is left for a margin to absorb (measured on Intersection φ2: welfare 0.746 with it, 0.741 with
the sampled default ``margin_fraction`` = 0.5, both exact ε-Nash equilibria)."""


def default_sources(candidates: str, model: str = "sampled") -> list[CandidateSource]:
    """The candidate sources that ``SearchConfig.candidates`` names (on ``model``: "sampled" or "exact")."""
    planned = PlannedCandidates(EXACT_PLANNER if model == "exact" else None)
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
    lists: Sequence[Sequence[Candidate]], sources: Sequence[CandidateSource], games: PunishmentGames, config: SearchConfig
) -> list[list[Candidate]]:
    """Give every candidate its welfare on M̃ as its ordering key (``"both"``: one scale for all).

    Model sources already estimate on M̃; the others' estimates (Monte Carlo) are replaced by Ĵ on M̃,
    for the candidates within ``RANKING_WINDOW`` of the best welfare of a source whose candidates
    pass on M̃ by construction (``accepted_on_model``).
    """
    best_planned = max(
        (c.welfare for src, cands in zip(sources, lists) if getattr(src, "accepted_on_model", False) for c in cands),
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
            v = verify_candidate(c, games, epsilon=config.epsilon, delta=config.delta)
            kept.append(dataclasses.replace(c, welfare=v.welfare, record={**c.record, "welfare_mc": c.welfare}))
        kept.sort(key=lambda c: -c.welfare)
        out.append([dataclasses.replace(c, rank=r) for r, c in enumerate(kept)])
    return out


def estimate_model(
    sampler: Sampler, config: SearchConfig, horizon: int, *, memory_states: int, rm_states: int
) -> tuple[EmpiricalGame, int]:
    """BFS-ESTIMATE (Alg. 5) once per search, with K = ``config.samples_per_pair`` or, for ``"pac"``,
    the K of line 2 for |M| = ``memory_states`` and |Q| = ``rm_states``; returns (M̃, K). With
    ``config.model == "exact"``: (M, 0), the true model and no draw (``markov.estimate.exact_model``).

    Raises:
        ValueError: ``"pac"`` would take more than ``config.max_pac_samples`` simulator steps.
    """
    if config.model == "exact":
        return exact_model(sampler, horizon=horizon, max_states=config.max_states), 0
    with sampler.phase("estimation"):
        k = resolved_samples_per_pair(config)
        if k == "pac":
            probe = bfs_estimate(sampler, samples_per_pair=64, horizon=horizon, max_states=config.max_states)
            k = pac_samples_per_pair(
                delta=config.delta, p=config.p, num_states=probe.num_states, memory_states=memory_states,
                rm_states=rm_states, horizon=horizon, joint_actions=probe.num_joint_actions,
            )
            total = float(k) * probe.num_states * probe.num_joint_actions
            if total > config.max_pac_samples:
                raise ValueError(
                    f'samples_per_pair="pac" needs K = {k:.3g} samples per (state, joint action), '
                    f"{total:.3g} simulator steps for |S̃|={probe.num_states}, |A|={probe.num_joint_actions}; "
                    f"that exceeds max_pac_samples={config.max_pac_samples:.3g}. Use an integer K (the result "
                    "reports the δ it certifies) or raise max_pac_samples"
                )
        split = heldout_split(int(k)) if config.certify else 0
        model = bfs_estimate(sampler, samples_per_pair=int(k), horizon=horizon, max_states=config.max_states, split=split)
    return model, int(k)


def heldout_split(k: int) -> int:
    """Draws per pair that fix the cells of its confidence set (a tenth, at least one; K = 1: none)."""
    return max(1, k // 10) if k > 1 else 0


def _certificate(
    accepted: CandidateVerdict, games: PunishmentGames, policy: Any, config: SearchConfig,
    sets_of: Callable[[EmpiricalGame], ConfidenceSets] | None,
) -> Certificate | None:
    """ε̄ of π ⋈ τ from the estimation samples (None when they kept no held-out draws); the robust DP's
    graph listed from the accepted candidate's support graph (``robust_join``)."""
    model = games.model
    if not config.certify or model.heldout_next is None:
        return None
    sets = sets_of(model) if sets_of is not None else confidence_sets(
        model, config.p, max_pairs=config.max_states * model.num_joint_actions
    )
    problem = robust_problem_of(accepted.support, games, sets, policy)
    return certify(model, policy, games.machines, p=config.p, sets=sets, problem=problem, weights=False)  # no sampling follows


def _rule_of(fields: Mapping[str, Any]) -> AdaptiveRule:
    """An ``AdaptiveRule`` from its fields (a record's ``settings``), naming any unknown one."""
    known = {f.name for f in dataclasses.fields(AdaptiveRule)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise TypeError(f"estimation has no setting(s) {unknown}; its settings: {sorted(known)}")
    return AdaptiveRule(**fields)


def _samples_needed(certificate: Certificate | None, model: EmpiricalGame, config: SearchConfig) -> int | None:
    """The estimation samples ε̄'s own formula projects for reaching ε (``certificate.forecast``), or None."""
    if certificate is None:
        return None
    forecast = forecast_samples(
        certificate.epsilon_bound, heldout_samples=certificate.heldout_samples, pairs=certificate.pairs, p=certificate.p,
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
