"""Compositional RL of §6.4: edge policies by Q-learning, reach distributions, path policies."""

from .policies import INITIAL_MEMORY, EdgePolicy, JointPolicy, PathPolicy
from .qlearning import QLearningConfig, learn_edge_policy, reach_distribution

__all__ = ["INITIAL_MEMORY", "EdgePolicy", "JointPolicy", "PathPolicy", "QLearningConfig", "learn_edge_policy", "reach_distribution"]
