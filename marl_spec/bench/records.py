"""Run records on disk: read one, and say exactly what is wrong with a corrupt one.

A record is corrupt when it is not JSON, not an object, lacks a field the tables read, holds
a value of the wrong kind (e.g. ``"welfare": "NaN?"``), or sits at the path of another run: a
record knows its own game, spec, algorithm and seed, and a file at
``runs/<game>/phi<k>/<algorithm>/seed<s>.json`` must be the record of that run (a record copied
to another seed's or game's path is not counted there). The harness reports a corrupt record by
its path and runs the task again; the tables skip it, naming the file.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

from ..jsonio import JSONFileError, read_json_file

__all__ = ["STATUSES", "inspect_record", "path_identity", "record_problem"]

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
    if not isinstance(data["seed"], int) or isinstance(data["seed"], bool) or not isinstance(data["algorithm"], str):
        return f"algorithm {data['algorithm']!r} / seed {data['seed']!r} of the wrong kind"
    for key in _NUMBERS:
        if not _number(data.get(key)):
            return f"{key} is {data.get(key)!r}, not a finite number"
    scores = data.get("scores")
    if scores is not None and (not isinstance(scores, dict) or not all(_number(v) for v in scores.values())):
        return "scores is not a mapping agent -> number"
    if data["status"] == "ok" and data.get("welfare") is None and data.get("epsilon_min") is not None:
        return "an ok record with ε_min but no welfare"
    return None


_PHI = re.compile(r"phi([1-9][0-9]*)", re.ASCII)
_SEED = re.compile(r"seed(0|[1-9][0-9]*)\.json", re.ASCII)


def path_identity(path: str | os.PathLike[str]) -> tuple[str, int, str, int] | None:
    """(game, spec, algorithm, seed) that a record's path names, for a path laid out as
    ``.../<game>/phi<k>/<algorithm>/seed<s>.json`` (``runner.record_path``); None for any other."""
    parts = Path(path).parts[-4:]
    if len(parts) < 4:
        return None
    game, phi, algorithm, seed = parts
    k, s = _PHI.fullmatch(phi), _SEED.fullmatch(seed)
    if k is None or s is None:
        return None
    return game, int(k.group(1)), algorithm, int(s.group(1))


def _identity_problem(data: dict[str, Any], path: str | os.PathLike[str]) -> str | None:
    named = path_identity(path)
    if named is None:
        return None
    own = (data["game"], data["spec"], data["algorithm"], data["seed"])
    if own != named:
        return (f"the record of {own[0]} φ{own[1]} {own[2]} seed {own[3]!r} sits at the path of "
                f"{named[0]} φ{named[1]} {named[2]} seed {named[3]}")
    return None


def inspect_record(path: str | os.PathLike[str]) -> tuple[dict[str, Any] | None, str | None]:
    """(record, None) for a sound record, (None, None) when there is none, (None, problem) when
    corrupt: unreadable, not UTF-8, not JSON, nested too deeply, with a bad field, or the record
    of another run than its path names (``path_identity``)."""
    if not os.path.lexists(path):
        return None, None
    try:
        data = read_json_file(path, "record")
    except JSONFileError as exc:
        return None, exc.reason.removeprefix("is ")  # "not valid JSON (...)", "not UTF-8 text (...)", ...
    problem = record_problem(data) or _identity_problem(data, path)
    return (None, problem) if problem else (data, None)
