"""Single Lane (thesis §6.7.1): three agents on one lane; see ``env`` and ``specs``."""

from . import specs
from .env import FORWARD, STAY, SingleLaneEnv, make

__all__ = ["SingleLaneEnv", "make", "specs", "STAY", "FORWARD"]
