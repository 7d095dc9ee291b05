"""Run records on disk: read one, and say exactly what is wrong with a corrupt one.

A record is corrupt when it is not JSON, not an object, lacks a field the tables read, or holds
a value of the wrong kind (e.g. ``"welfare": "NaN?"``). The harness reports a corrupt record by
its path and runs the task again; the tables skip it, naming the file.
"""

from __future__ import annotations

import math
import os
from typing import Any

from ..jsonio import JSONFileError, read_json_file

__all__ = ["STATUSES", "inspect_record", "record_problem"]

STATUSES = ("ok", "no-equilibrium", "timeout", "error")
_NUMBERS = ("welfare", "epsilon_min", "samples", "wall_time", "cpu_time", "algorithm_wall_time", "evaluation_time")


def _number(value: Any) -> bool:
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value))


def record_problem(data: Any) -> str | None:
    """What is wrong with a loaded record (None when it is sound)."""
    if not isinstance(data, dict):
        return f"not a JSON object but {type(data).__name__}"
    for key in ("game", "spec", "algorithm", "seed", "status"):
        if key not in data:
            return f"no {key!r} field"
    if data["status"] not in STATUSES:
        return f"unknown status {data['status']!r}"
    if not isinstance(data["spec"], int) or isinstance(data["spec"], bool) or not isinstance(data["game"], str):
        return f"game {data['game']!r} / spec {data['spec']!r} of the wrong kind"
    for key in _NUMBERS:
        if not _number(data.get(key)):
            return f"{key} is {data.get(key)!r}, not a finite number"
    scores = data.get("scores")
    if scores is not None and (not isinstance(scores, dict) or not all(_number(v) for v in scores.values())):
        return "scores is not a mapping agent -> number"
    if data["status"] == "ok" and data.get("welfare") is None and data.get("epsilon_min") is not None:
        return "an ok record with ε_min but no welfare"
    return None


def inspect_record(path: str | os.PathLike[str]) -> tuple[dict[str, Any] | None, str | None]:
    """(record, None) for a sound record, (None, None) when there is none, (None, problem) when
    corrupt: unreadable, not UTF-8, not JSON, nested too deeply or with a bad field."""
    if not os.path.lexists(path):
        return None, None
    try:
        data = read_json_file(path, "record")
    except JSONFileError as exc:
        return None, exc.reason.removeprefix("is ")  # "not valid JSON (...)", "not UTF-8 text (...)", ...
    problem = record_problem(data)
    return (None, problem) if problem else (data, None)
