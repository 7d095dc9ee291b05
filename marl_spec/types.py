"""Type aliases shared across marl_spec."""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import TypeVar

from .progress import ProgressCallback

__all__ = ["AgentID", "EnvState", "JointAction", "JointActionTuple", "Distribution", "ProgressCallback"]

AgentID = Hashable
"""A PettingZoo agent id (a string in the built-in games)."""
EnvState = Hashable
"""A game snapshot: hashable, immutable and complete (see ``RestorableGame.snapshot``)."""
JointAction = Mapping[AgentID, int]
"""One action per agent."""
JointActionTuple = tuple[int, ...]
"""A joint action as a tuple in the game's agent order."""
T = TypeVar("T", bound=Hashable)
Distribution = Mapping[T, float]
"""A finite distribution: outcome -> probability."""
