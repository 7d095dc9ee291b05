"""HIGHNASHSEARCH (Alg. 3) with VERIFYNASH (Alg. 6).

    candidates ← PRIORITIZEDENUMERATION(M, φ₁ … φₙ)         # path policies, best welfare first
    M̃ ← BFS-ESTIMATE(M, δ, p)                               # once, reused for every candidate
    V^⊤_j ← min-max value iteration on M̃ × ℛ_j, for every j  # independent of the candidate
    for π in candidates:
        dev_j, Ĵ_j ← values of the punishment game ℳ̃_j^π     # exact on M̃
        if dev_j ≤ Ĵ_j + ε − δ for all j: return π ⋈ τ       # τ = PUNSTRAT(coalition strategies)
    return "no ε-Nash equilibrium found" (with the best candidate and its deviations)
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import __version__
from ..graph.abstract import abstract_graph
from ..learning.qlearning import QLearningConfig
from ..markov.estimate import bfs_estimate, certified_delta, pac_samples_per_pair
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.minmax import solve_deviated_game
from ..nash.punishment import deviation_values, punishment_tables, support_graph
from ..nash.reward_machine import reward_machine
from ..nash.verdict import NashPolicy
from ..rng import as_generator
from ..spec.ast import Spec
from ..types import AgentID
from ..validation import (
    check_callback,
    check_game_and_specs,
    check_nash_factors,
    check_seed,
    check_specs_on_state,
    in_range,
    optional_positive_int,
    positive_int,
    positive_number,
)
from .enumeration import Candidate, enumerate_candidates

__all__ = ["high_nash_search", "SearchResult", "SearchConfig", "validate_search_arguments"]

logger = logging.getLogger(__name__)

ProgressCallback = Callable[[str, int, int], None]


def _opt(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class SearchConfig:
    """Every setting of one HIGHNASHSEARCH run (defaults: the published ones); the CLI flags are
    generated from these fields."""

    epsilon: float = _opt(0.05, "Nash factor ε > 0")
    delta: float = _opt(0.01, "precision δ of the deviation estimates, 0 < δ < ε")
    p: float = _opt(0.05, "failure probability p of the PAC guarantee, 0 < p ≤ 1")
    edge_steps: int = _opt(20_000, "Q-learning steps per product edge (default: the game's default_edge_steps, else 20000)")
    rollouts: int = _opt(500, "rollouts per edge-success estimate and per candidate welfare estimate")
    samples_per_pair: int | str = _opt(2000, 'K of BFS-ESTIMATE per (state, joint action), or "pac" (Alg. 5, line 2)')
    exploration: float = _opt(0.15, "ε-greedy exploration of edge Q-learning")
    learning_rate: float = _opt(0.1, "Q-learning rate")
    discount: float = _opt(0.9, "Q-learning discount")
    episode_cap: int = _opt(20, "steps after which an edge episode is cut off")
    max_states: int = _opt(100_000, "BFS-ESTIMATE stops with StateBudgetExceeded beyond this many states")
    max_pac_samples: float = _opt(1e9, 'samples_per_pair="pac" refuses to spend more simulator steps than this')
    max_candidates: int | None = _opt(None, "verify at most this many candidates (default: all)")


@dataclass
class SearchResult:
    """What ``high_nash_search`` returns.

    Attributes:
        found: whether a candidate passed VERIFYNASH.
        policy: π ⋈ τ (a ``NashPolicy``) when found, else None.
        welfare: mean of ``scores`` (the accepted or, if none, the best candidate).
        scores: Ĵ_i(π) per agent, exact on the estimated model.
        scores_mc: the Monte-Carlo estimates of J_i(π) from the enumeration.
        deviations: dev_j per agent (min-max value of the punishment game).
        candidates: every verified candidate, in rank order, with its verdict.
        samples: simulator steps per phase (enumeration, estimation, evaluation) and total.
        verdict: "PAC-certified", "verified on the estimated model" or "no equilibrium found".
        certified_delta: the δ that the K used certifies at p (Lemma 6.9 / Thm. 6.10 inverted).
        requested_delta: the δ asked for (the acceptance margin is ε − δ).
        samples_per_pair: the K used by BFS-ESTIMATE.
        punishments_pure: whether every punishment strategy is pure (None when not found).
        wall_time, cpu_time: seconds.
        config: the ``SearchConfig`` as a dict; seed: the seed (None for a Generator).
        stats: sizes and solver counters (model states, candidates enumerated, stage games, …).
        game: the game's name, when the caller sets it (``marl-search run`` writes it into the
            JSON; ``high_nash_search`` leaves it empty).
        specs: agent → its spec as text.
    """

    found: bool
    policy: NashPolicy | None
    welfare: float
    scores: dict[str, float]
    scores_mc: dict[str, float]
    deviations: dict[str, float]
    candidates: list[dict[str, Any]]
    samples: dict[str, int]
    wall_time: float
    cpu_time: float
    verdict: str
    certified_delta: float
    requested_delta: float
    samples_per_pair: int
    punishments_pure: bool | None
    config: dict[str, Any]
    seed: int | None
    stats: dict[str, Any] = field(default_factory=dict)
    game: str = ""
    specs: dict[str, str] = field(default_factory=dict)

    def to_json(self, *, include_policy: bool = True) -> dict[str, Any]:
        """Plain JSON (the policy included unless ``include_policy=False``).

        Adds ``"algorithm": "high-nash"`` and ``"version"``; ``marl_spec.policy_from_json`` reads
        the ``"policy"`` entry back.
        """
        data = {f: getattr(self, f) for f in self.__dataclass_fields__ if f != "policy"}
        data["algorithm"] = "high-nash"
        data["version"] = __version__
        data["policy"] = self.policy.to_json() if (include_policy and self.policy is not None) else None
        return data

    def summary(self) -> str:
        """A few lines for a terminal: verdict, welfare, J/dev/gain per agent, samples, candidates and time."""
        lines = [
            f"verdict: {self.verdict} (ε={self.config['epsilon']}, δ={self.requested_delta}; "
            f"K={self.samples_per_pair} certifies δ={self.certified_delta:.3g} at p={self.config['p']})",
            f"welfare: {self.welfare:.3f}",
        ]
        for agent in self.scores:
            lines.append(
                f"  {agent}: J={self.scores[agent]:.3f} (MC {self.scores_mc.get(agent, float('nan')):.3f})  "
                f"dev={self.deviations[agent]:.3f}  gain={self.deviations[agent] - self.scores[agent]:+.3f}"
            )
        s = self.samples
        lines.append(
            f"samples: {s['total'] / 1e6:.3f}M (enumeration {s['enumeration'] / 1e6:.3f}M, "
            f"estimation {s['estimation'] / 1e6:.3f}M, evaluation {s['evaluation'] / 1e6:.3f}M)"
        )
        lines.append(f"candidates verified: {len(self.candidates)}; time: {self.wall_time:.1f}s wall, {self.cpu_time:.1f}s CPU")
        if self.punishments_pure is not None:
            lines.append(f"punishments: {'all pure' if self.punishments_pure else 'some mixed (correlated among punishers)'}")
        return "\n".join(lines)


def validate_search_arguments(game: Any, specs: Mapping[AgentID, Spec], config: SearchConfig) -> None:
    """Raise ``ValueError`` naming the bad argument (0 < ε ≤ 1, 0 < δ < ε, 0 < p ≤ 1, specs per agent)."""
    check_nash_factors(config.epsilon, config.delta, config.p)
    positive_number("max_pac_samples", config.max_pac_samples)
    optional_positive_int("max_candidates", config.max_candidates)
    for name in ("edge_steps", "rollouts", "episode_cap", "max_states"):
        positive_int(name, getattr(config, name))
    k = config.samples_per_pair
    if not (k == "pac" or (isinstance(k, int) and not isinstance(k, bool) and k >= 1)):
        raise ValueError(f'samples_per_pair must be a positive integer or "pac", got {k!r}')
    for name in ("exploration", "learning_rate", "discount"):
        in_range(name, getattr(config, name), 0.0, 1.0)
    check_game_and_specs(game, specs, "HIGHNASHSEARCH")


def high_nash_search(
    game: Any,
    specs: Mapping[AgentID, Spec],
    *,
    epsilon: float = 0.05,
    delta: float = 0.01,
    p: float = 0.05,
    seed: int | None = 0,
    edge_steps: int | None = None,
    rollouts: int = 500,
    samples_per_pair: int | str = 2000,
    on_progress: ProgressCallback | None = None,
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
            if it has one, else 20,000).
        rollouts: rollouts per edge-success and per welfare estimate.
        samples_per_pair: K of BFS-ESTIMATE, or ``"pac"`` (Alg. 5, line 2: astronomically large for
            any real game — e.g. > 10¹² for Intersection φ1 — and refused beyond ``max_pac_samples``).
        on_progress: called with (phase, done, total).
        **options: further ``SearchConfig`` fields (``episode_cap``, ``exploration``, ``max_states``, …).

    Notes:
        Joint action 0 (every agent's action 0) is the default action of the learned edge
        policies: it is played in states Q-learning never visited, and ties in the Q-table go
        to it. The game is left in an arbitrary state afterwards; reset it before using it.

    Returns:
        A ``SearchResult``; ``found`` is False (with the best candidate's numbers) if no candidate passes.

    Raises:
        ValueError: invalid ε, δ, p, settings, or specs that do not match the game's agents.
        GameCapabilityError: the game lacks ``snapshot``/``restore`` or a needed attribute.
        StateBudgetExceeded: BFS-ESTIMATE found more than ``max_states`` states.
    """
    if edge_steps is None:
        edge_steps = int(getattr(game, "default_edge_steps", 20_000))
    unknown = set(options) - set(SearchConfig.__dataclass_fields__)
    if unknown:
        raise TypeError(f"unknown option(s) {sorted(unknown)}; valid: {sorted(SearchConfig.__dataclass_fields__)}")
    config = SearchConfig(
        epsilon=epsilon, delta=delta, p=p, edge_steps=edge_steps, rollouts=rollouts,
        samples_per_pair=samples_per_pair, **options,
    )
    validate_search_arguments(game, specs, config)
    check_seed(seed)
    check_callback("on_progress", on_progress)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, who="HIGHNASHSEARCH")
    agents = list(sampler.agents)
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    specs = {a: specs[a] for a in agents}
    graphs = {a: abstract_graph(s) for a, s in specs.items()}
    rms = {a: reward_machine(s) for a, s in specs.items()}
    default_action = 0
    qconfig = QLearningConfig(
        edge_steps=config.edge_steps, exploration=config.exploration, learning_rate=config.learning_rate,
        discount=config.discount, episode_cap=config.episode_cap, rollouts=config.rollouts,
    )
    # Alg. 4
    candidates = list(
        enumerate_candidates(
            sampler, graphs, rms, horizon=horizon, config=qconfig, welfare_rollouts=config.rollouts,
            default_action=default_action, rng=rng, on_progress=on_progress,
        )
    )
    max_path = max((len(c.path) for c in candidates), default=1)
    q_max = max(rm.size for rm in rms.values())
    # Alg. 5, once per search
    with sampler.phase("estimation"):
        k = config.samples_per_pair
        if k == "pac":
            probe = bfs_estimate(sampler, samples_per_pair=64, horizon=horizon, max_states=config.max_states)
            k = pac_samples_per_pair(
                delta=config.delta, p=config.p, num_states=probe.num_states, memory_states=max_path,
                rm_states=q_max, horizon=horizon, joint_actions=probe.num_joint_actions,
            )
            total = float(k) * probe.num_states * probe.num_joint_actions
            if total > config.max_pac_samples:
                raise ValueError(
                    f'samples_per_pair="pac" needs K = {k:.3g} samples per (state, joint action), '
                    f"{total:.3g} simulator steps for |S̃|={probe.num_states}, |A|={probe.num_joint_actions}; "
                    f"that exceeds max_pac_samples={config.max_pac_samples:.3g}. Use an integer K (the result "
                    "reports the δ it certifies) or raise max_pac_samples"
                )
        model = bfs_estimate(sampler, samples_per_pair=int(k), horizon=horizon, max_states=config.max_states)
    if on_progress is not None:
        on_progress("estimation", 1, 1)
    solver = ZeroSumSolver()
    machines = [rms[a] for a in agents]
    tops = [solve_deviated_game(model, machines[j], j, solver=solver) for j in range(len(agents))]
    labels = [np.array([rm.label(s) for s in model.states], dtype=np.int64) for rm in machines]
    # Alg. 3 / Alg. 6
    verified: list[dict[str, Any]] = []
    accepted: Candidate | None = None
    accepted_graph = None
    best: tuple[Candidate, list[float], list[float]] | None = None
    margin = config.epsilon - config.delta
    for cand in candidates:
        if config.max_candidates is not None and len(verified) >= config.max_candidates:
            break
        graph = support_graph(model, cand.policy, machines, labels)
        devs, scores = deviation_values(graph, model, tops)
        ok = all(d <= s + margin + 1e-12 for d, s in zip(devs, scores))
        record = {
            "rank": cand.rank,
            "active": list(cand.active),
            "path": [list(v) for v in cand.path],
            "welfare_mc": cand.welfare,
            "welfare": float(np.mean(scores)),
            "scores": dict(zip(agents, scores)),
            "scores_mc": dict(cand.scores),
            "deviations": dict(zip(agents, devs)),
            "edge_success": cand.edge_success,
            "memory_states": graph.memories(),
            "accepted": ok,
        }
        verified.append(record)
        if best is None:
            best = (cand, devs, scores)
        if on_progress is not None:
            on_progress("verification", len(verified), len(candidates))
        if ok:
            accepted, accepted_graph = cand, graph
            best = (cand, devs, scores)
            break
    warnings: list[str] = []
    if accepted is not None and not accepted.active and all(
        not any(v > 0 for v in rec.get("edge_success", []) or [0]) for rec in verified if rec["active"]
    ):
        warnings.append(
            "only the empty coalition (B = ∅, welfare 0) passed and no learned edge ever succeeded: the edge "
            "policies learned nothing — raise edge_steps, check the specs' predicates, or make action 0 a sensible default"
        )
        logger.warning(warnings[-1])
    policy = None
    pure = None
    if accepted is not None and accepted_graph is not None:
        tables = punishment_tables(accepted_graph, model, tops)
        punishments = [
            {(t, model.states[s], q): dist for (t, s, q), dist in table.items()} for table in tables
        ]
        policy = NashPolicy(accepted.policy, machines, punishments)
        pure = policy.all_pure
    memory_states = verified[-1]["memory_states"] if verified else 1
    cert = certified_delta(
        samples_per_pair=int(k), p=config.p, num_states=model.num_states, memory_states=max(memory_states, 1),
        rm_states=q_max, horizon=horizon, joint_actions=model.num_joint_actions,
    )
    if accepted is None:
        verdict = "no equilibrium found"
    elif cert <= config.delta:
        verdict = "PAC-certified"
    else:
        verdict = "verified on the estimated model"
    samples = {
        "enumeration": int(sampler.by_phase.get("enumeration", 0)),
        "estimation": int(sampler.by_phase.get("estimation", 0)),
        "evaluation": int(sampler.by_phase.get("evaluation", 0)),
    }
    samples["total"] = int(sampler.steps)
    if best is not None:
        cand, devs, scores = best
        scores_d = {str(a): float(v) for a, v in zip(agents, scores)}
        devs_d = {str(a): float(v) for a, v in zip(agents, devs)}
        scores_mc = {str(a): float(v) for a, v in cand.scores.items()}
    else:  # pragma: no cover - there is always the B = ∅ candidate
        scores_d, devs_d, scores_mc = {}, {}, {}
    return SearchResult(
        found=accepted is not None,
        policy=policy,
        welfare=float(np.mean(list(scores_d.values()))) if scores_d else 0.0,
        scores=scores_d,
        scores_mc=scores_mc,
        deviations=devs_d,
        candidates=verified,
        samples=samples,
        wall_time=time.perf_counter() - wall0,
        cpu_time=time.process_time() - cpu0,
        verdict=verdict,
        certified_delta=cert,
        requested_delta=config.delta,
        samples_per_pair=int(k),
        punishments_pure=pure,
        config=asdict(config),
        seed=seed if isinstance(seed, int) else None,
        stats={
            "model_states": model.num_states,
            "joint_actions": model.num_joint_actions,
            "candidates_enumerated": len(candidates),
            "stage_games": sum(t.stage_games for t in tops),
            "non_saddle_stage_games": sum(t.non_saddle for t in tops),
            "distinct_games_solved": solver.solved,
            "solver_methods": dict(solver.by_method),
            "reward_machine_states": {str(a): rms[a].size for a in agents},
            "warnings": warnings,
        },
        specs={str(a): str(s) for a, s in specs.items()},
        game=str(getattr(game, "metadata", {}).get("name", type(game).__name__)),
    )
