"""``plan_candidates``: the planner's passes in order (reachability, thresholds, backup, extraction)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ...markov.empirical import EmpiricalGame
from ...nash.minmax import PunisherValues
from ...spectrl.reward_machine import RewardMachine
from ...types import ProgressCallback
from .backup import Backup, Options, last_options
from .config import TOLERANCE, PlannerConfig
from .extraction import PlannedCandidate, extract_candidates
from .reachability import forward_layers, layer_transitions, same_transitions
from .thresholds import incentive_thresholds, pair_samples

__all__ = ["plan_candidates"]


def plan_candidates(
    model: EmpiricalGame,
    rms: Sequence[RewardMachine],
    tops: Sequence[PunisherValues],
    *,
    margin: float,
    labels: Sequence[npt.NDArray[np.int64]] | None = None,
    config: PlannerConfig | None = None,
    on_progress: ProgressCallback | None = None,
) -> list[PlannedCandidate]:
    """Plan welfare-maximizing joint policies on M̃ × ℛ⃗ whose every node keeps h^j ≤ margin.

    Args:
        model: M̃ from BFS-ESTIMATE.
        rms: ℛ_j per agent, in the model's agent order.
        tops: the punisher values of ``nash.minmax.solve_deviated_game`` per agent.
        margin: ε − δ, the acceptance margin of VERIFYNASH.
        labels: per agent, the reward-machine label of every model state (computed if omitted).
        config: planner settings.
        on_progress: called with ("planning", steps done, H) (``marl_spec.progress``).

    Returns:
        Up to ``config.max_candidates`` distinct plans, best welfare on M̃ first (possibly empty
        when no plan satisfies the local constraints at the root).
    """
    config = config or PlannerConfig()
    n = len(rms)
    agents = list(model.agents)
    if labels is None:
        labels = [np.array([rm.label(s) for s in model.states], dtype=np.int64) for rm in rms]
    m = float(margin) * config.fraction_on(model.exact) - TOLERANCE
    horizon = model.horizon
    num_a = model.num_joint_actions
    layers = forward_layers(model, rms, labels)
    reward = [top.reward for top in tops]  # (S, Q_j)
    samples, unseen = pair_samples(model)
    if not config.smoothing:
        unseen = np.zeros_like(unseen)
    theta, theta_p = incentive_thresholds(
        model, layers, tops, samples, m, float(margin) - TOLERANCE, float(config.confidence)
    )
    binding = [j for j in range(n) if any(bool(np.any(th[:, j] > 0.0)) for th in theta)]
    targets: list[tuple[int, float] | None] = [None] + [(j, w) for j in binding for w in config.levels]
    num_o = len(targets)
    options: list[Options] = [None] * (horizon + 1)  # type: ignore[list-item]
    options[horizon] = last_options(layers[horizon], reward, targets)
    stats: dict[str, Any] = {
        "nodes": int(sum(len(layer.s) for layer in layers)), "edges": 0, "infeasible_pairs": 0,
        "binding_agents": [str(agents[j]) for j in binding], "options": num_o,
    }
    backup = Backup(
        n, num_a, reward, targets, binding, tuple(config.levels), float(config.discount), config, stats, samples,
        unseen,
    )
    trans: sp.csr_matrix | None = None
    for t in range(horizon - 1, -1, -1):
        if trans is None or not same_transitions(layers[t], layers[t + 1]):
            trans = layer_transitions(model, layers[t], len(layers[t + 1].s))
        stats["edges"] += int(trans.nnz)
        options[t] = backup(layers[t], options[t + 1], trans, theta[t], theta_p[t] if theta_p else None)
        theta[t] = None  # type: ignore[call-overload]
        if theta_p:
            theta_p[t] = None  # type: ignore[call-overload]
        if t > 0:
            options[t + 1].values = options[t + 1].low = options[t + 1].objective = None  # no longer needed
        if on_progress is not None:
            on_progress("planning", horizon - t, horizon)
    return extract_candidates(model, agents, layers, options, targets, config, stats)
