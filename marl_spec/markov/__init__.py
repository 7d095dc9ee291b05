"""Markov-game side: the game protocol, the counting sampler, BFS-ESTIMATE and the estimated model."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .adapters import DeepCopyAdapter
    from .empirical import EmpiricalGame
    from .estimate import bfs_estimate, certified_delta, pac_samples_per_pair
    from .protocols import RestorableGame, TransitionModel, has_transition_model, require_capability
    from .sampler import Sampler

__all__ = [
    "RestorableGame", "TransitionModel", "require_capability", "has_transition_model", "Sampler",
    "EmpiricalGame", "bfs_estimate", "pac_samples_per_pair", "certified_delta", "DeepCopyAdapter",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["DeepCopyAdapter"], ".adapters"),
    **dict.fromkeys(["EmpiricalGame"], ".empirical"),
    **dict.fromkeys(["bfs_estimate", "certified_delta", "pac_samples_per_pair"], ".estimate"),
    **dict.fromkeys(["RestorableGame", "TransitionModel", "has_transition_model", "require_capability"], ".protocols"),
    **dict.fromkeys(["Sampler"], ".sampler"),
})
