"""Gridworld (thesis §6.7.1): two agents on a 4×4 grid; see ``env`` and ``specs``."""

from . import specs
from .env import DOWN, LEFT, MOVES, RIGHT, STAY, UP, GridworldEnv, make

__all__ = ["renderer", "GridworldEnv", "make", "specs", "STAY", "UP", "RIGHT", "DOWN", "LEFT", "MOVES"]


def renderer() -> type:
    """The frame renderer of ``marl-search render`` (imported on demand: it needs the drawing libraries)."""
    from .render import GridworldRenderer

    return GridworldRenderer
