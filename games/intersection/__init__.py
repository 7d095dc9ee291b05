"""Intersection (thesis §6.7.1): cars on two crossing roads; see ``env`` and ``specs``."""

from . import specs
from .env import EW, MOVE, NS, STAY, IntersectionEnv, make

__all__ = ["IntersectionEnv", "make", "specs", "STAY", "MOVE", "NS", "EW"]
