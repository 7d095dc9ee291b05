"""The baselines of §6.7.2: NVI (Alg. 7) and MAQRM (Alg. 8)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .common import BaselineResult, TimedPolicy
    from .maqrm import maqrm
    from .nvi import nash_value_iteration

__all__ = ["BaselineResult", "TimedPolicy", "nash_value_iteration", "maqrm"]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["BaselineResult", "TimedPolicy"], ".common"),
    **dict.fromkeys(["maqrm"], ".maqrm"),
    **dict.fromkeys(["nash_value_iteration"], ".nvi"),
})
