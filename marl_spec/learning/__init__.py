"""Compositional RL of §6.4: edge policies by Q-learning, reach distributions, path policies."""

from .policies import EdgePolicy, PathPolicy
from .qlearning import QLearningConfig, learn_edge_policy, reach_distribution

__all__ = ["EdgePolicy", "PathPolicy", "QLearningConfig", "learn_edge_policy", "reach_distribution"]
