"""Compositional RL of §6.4: edge policies by Q-learning, reach distributions, path policies."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .config import QLearningConfig
    from .policies import EdgePolicy, PathPolicy
    from .qlearning import learn_edge_policy, reach_distribution

__all__ = ["EdgePolicy", "PathPolicy", "QLearningConfig", "learn_edge_policy", "reach_distribution"]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["EdgePolicy", "PathPolicy"], ".policies"),
    **dict.fromkeys(["QLearningConfig"], ".config"),
    **dict.fromkeys(["learn_edge_policy", "reach_distribution"], ".qlearning"),
})
