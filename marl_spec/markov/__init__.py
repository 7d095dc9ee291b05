"""Markov-game side: the game protocol, the counting sampler, BFS-ESTIMATE and the estimated model."""

from .adapters import DeepCopyAdapter
from .empirical import EmpiricalGame
from .estimate import bfs_estimate, certified_delta, pac_samples_per_pair
from .protocols import RestorableGame, TransitionModel, has_transition_model, require_capability
from .sampler import Sampler

__all__ = [
    "RestorableGame", "TransitionModel", "require_capability", "has_transition_model", "Sampler",
    "EmpiricalGame", "bfs_estimate", "pac_samples_per_pair", "certified_delta", "DeepCopyAdapter",
]
