"""The benchmark harness (``marl-search bench``): Tables 6.1-6.3 reproduced, resumably."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from ..published import ALGORITHMS, MAQRM_STEPS, NVI_SAMPLES, default_settings
    from .harness import grid, pending_tasks, read_record, run_grid
    from .runner import RunTask, record_path, run_task
    from .tables import render_tables, summarize, write_tables

__all__ = [
    "grid", "pending_tasks", "read_record", "run_grid", "RunTask", "record_path", "run_task",
    "ALGORITHMS", "MAQRM_STEPS", "NVI_SAMPLES", "default_settings", "render_tables", "summarize", "write_tables",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["ALGORITHMS", "MAQRM_STEPS", "NVI_SAMPLES", "default_settings"], "..published"),
    **dict.fromkeys(["grid", "pending_tasks", "read_record", "run_grid"], ".harness"),
    **dict.fromkeys(["RunTask", "record_path", "run_task"], ".runner"),
    **dict.fromkeys(["render_tables", "summarize", "write_tables"], ".tables"),
})
