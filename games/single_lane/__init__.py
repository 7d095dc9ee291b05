"""Single Lane (thesis §6.7.1): three agents on one lane; see ``env`` and ``specs``."""

from . import specs
from .env import FORWARD, STAY, SingleLaneEnv, make

__all__ = ["renderer", "SingleLaneEnv", "make", "specs", "STAY", "FORWARD"]


def renderer() -> type:
    """The frame renderer of ``marl-search render`` (imported on demand: it needs the drawing libraries)."""
    from .render import SingleLaneRenderer

    return SingleLaneRenderer
