"""The settings of LearnEdgePolicy (Alg. 4, line 9), apart from the learner so that configurations
(``SearchConfig``, the CLI's flags) can be read without importing it."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["QLearningConfig"]


@dataclass(frozen=True)
class QLearningConfig:
    """Settings of LearnEdgePolicy (defaults: the published ones, §6.7)."""

    edge_steps: int = 20_000
    """Q-learning steps per product edge."""
    exploration: float = 0.15
    """ε of ε-greedy."""
    learning_rate: float = 0.1
    discount: float = 0.9
    episode_cap: int = 20
    """Steps after which an edge episode is cut off."""
    rollouts: int = 500
    """Rollouts to estimate each edge's success probability and reach distribution."""
