"""Intersection (thesis §6.7.1): cars on two crossing roads; see ``env`` and ``specs``."""

from . import specs
from .env import EW, MOVE, NS, STAY, IntersectionEnv, make

__all__ = ["renderer", "IntersectionEnv", "make", "specs", "STAY", "MOVE", "NS", "EW"]


def renderer() -> type:
    """The frame renderer of ``marl-search render`` (imported on demand: it needs the drawing libraries)."""
    from .render import IntersectionRenderer

    return IntersectionRenderer
