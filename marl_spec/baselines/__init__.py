"""The baselines of §6.7.2: NVI (Alg. 7) and MAQRM (Alg. 8)."""

from .common import BaselineResult, TimedPolicy
from .maqrm import maqrm
from .nvi import nash_value_iteration

__all__ = ["BaselineResult", "TimedPolicy", "nash_value_iteration", "maqrm"]
