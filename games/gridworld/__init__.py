"""Gridworld (thesis §6.7.1): two agents on a 4×4 grid; see ``env`` and ``specs``."""

from . import specs
from .env import DOWN, LEFT, MOVES, RIGHT, STAY, UP, GridworldEnv, make

__all__ = ["GridworldEnv", "make", "specs", "STAY", "UP", "RIGHT", "DOWN", "LEFT", "MOVES"]
