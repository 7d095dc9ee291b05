"""Plain-JSON (de)serialization of policies and results, and atomic result files.

Snapshots become nested JSON lists and come back as nested tuples. Predicates are stored
in the text syntax and re-resolved through the game's registry on load, so loading needs
``predicates`` (a registry or the game). No pickle anywhere.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .graph.product import EdgeMonitor, _Track
from .learning.policies import EdgePolicy, PathPolicy
from .policy_schema import FORMAT_VERSION, POLICY_TYPES, check_policy_json, seal  # noqa: F401 - FORMAT_VERSION re-exported
from .spec.parser import parse_predicate, parse_spec
from .spec.predicates import TRUE, Predicate, Top

__all__ = [
    "to_jsonable",
    "from_jsonable",
    "path_policy_to_json",
    "path_policy_from_json",
    "nash_policy_to_json",
    "nash_policy_from_json",
    "policy_from_json",
    "write_json_atomic",
]

def to_jsonable(obj: Any) -> Any:
    """Tuples → lists, recursively (numpy scalars → Python numbers)."""
    if isinstance(obj, (tuple, list)):
        return [to_jsonable(x) for x in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        return obj.item()
    return obj


def from_jsonable(obj: Any) -> Any:
    """Lists → tuples, recursively (the inverse of ``to_jsonable`` for snapshots)."""
    if isinstance(obj, list):
        return tuple(from_jsonable(x) for x in obj)
    return obj


def _pred_text(pred: Predicate) -> str | None:
    return None if isinstance(pred, Top) else str(pred)


def _monitor_to_json(monitor: EdgeMonitor) -> dict[str, Any]:
    return {
        "predicates": [_pred_text(p) for p in monitor.predicates],
        "tracks": [
            {
                "agent": tr.agent,
                "safe1": tr.safe1,
                "safe2": tr.safe2,
                "target": tr.target,
                "post": tr.post,
                "allow_zero": tr.allow_zero,
            }
            for tr in monitor.tracks
        ],
        "stay": monitor.stay,
    }


def _monitor_from_json(data: Mapping[str, Any], predicates: Any) -> EdgeMonitor:
    preds = [TRUE if text is None else parse_predicate(text, predicates) for text in data["predicates"]]
    tracks = [_Track(**tr) for tr in data["tracks"]]
    return EdgeMonitor(tracks, data["stay"], preds)


def path_policy_to_json(policy: PathPolicy) -> dict[str, Any]:
    """Plain JSON of a ``PathPolicy`` (``"type": "PathPolicy"``, sealed with its checksum)."""
    return seal({
        "type": "PathPolicy",
        "agents": list(policy.agents),
        "joint_actions": [list(a) for a in policy.joint_actions],
        "active": list(policy.active),
        "path": [list(v) for v in policy.path],
        "default": policy.default,
        "edges": [
            {
                "monitor": _monitor_to_json(m),
                "success": e.success,
                "table": [[to_jsonable(s), list(ms), a] for (s, ms), a in sorted(e.table.items(), key=repr)],
            }
            for m, e in zip(policy.monitors, policy.edge_policies)
        ],
    })


def path_policy_from_json(data: Mapping[str, Any], predicates: Any) -> PathPolicy:
    """A ``PathPolicy`` from ``path_policy_to_json`` output.

    Args:
        data: the JSON object.
        predicates: the game, or its predicate registry, to re-resolve the stored predicate text.

    Raises:
        PolicyFormatError: malformed, of another format version or altered (names the JSON path).
        SpecError: a stored predicate does not parse against ``predicates``.

    """
    check_policy_json(data, predicates, expected="PathPolicy")
    monitors, edges = [], []
    for edge in data["edges"]:
        monitors.append(_monitor_from_json(edge["monitor"], predicates))
        table = {(from_jsonable(s), tuple(ms)): int(a) for s, ms, a in edge["table"]}
        edges.append(EdgePolicy(table=table, default=int(data["default"]), success=float(edge["success"])))
    return PathPolicy(
        data["agents"],
        [tuple(a) for a in data["joint_actions"]],
        [tuple(v) for v in data["path"]],
        monitors,
        edges,
        default=int(data["default"]),
        active=data["active"],
    )


def nash_policy_to_json(policy: Any) -> dict[str, Any]:
    """Plain JSON of a ``NashPolicy`` (``"type": "NashPolicy"``): path policy, specs as text, punishment tables."""
    return seal({
        "type": "NashPolicy",
        "path_policy": path_policy_to_json(policy.path_policy),
        "specs": [str(rm.spec) for rm in policy.machines],
        "punishments": [
            [[t, to_jsonable(s), q, [[list(c), p] for c, p in dist.items()]] for (t, s, q), dist in sorted(table.items(), key=repr)]
            for table in policy.punishments
        ],
        "all_pure": policy.all_pure,
    })


def nash_policy_from_json(data: Mapping[str, Any], predicates: Any) -> Any:
    """A ``NashPolicy`` from ``nash_policy_to_json`` output.

    Args:
        data: the JSON object.
        predicates: the game, or its predicate registry, to re-resolve specs and predicates.

    Raises:
        PolicyFormatError: malformed, of another format version or altered (names the JSON path).
        SpecError: a stored spec or predicate does not parse against ``predicates``.

    """
    check_policy_json(data, predicates, expected="NashPolicy")
    from .nash.reward_machine import reward_machine
    from .nash.verdict import NashPolicy

    path = path_policy_from_json(data["path_policy"], predicates)
    machines = [reward_machine(parse_spec(text, predicates)) for text in data["specs"]]
    punishments = [
        {(int(t), from_jsonable(s), int(q)): {tuple(c): float(p) for c, p in dist} for t, s, q, dist in table}
        for table in data["punishments"]
    ]
    return NashPolicy(path, machines, punishments)


def policy_from_json(data: Mapping[str, Any], predicates: Any) -> Any:
    """Load any policy written by ``to_json``: a ``PathPolicy``, ``NashPolicy`` or ``TimedPolicy``.

    Args:
        data: the policy's JSON object (``result_json["policy"]`` of a result file).
        predicates: the game, or its predicate registry: stored predicates and specs are text,
            re-resolved by name on load, so the game must be configured as when it was saved.

    Returns:
        The policy, in the ``JointPolicy`` interface.

    Raises:
        PolicyFormatError: not a policy, an unknown ``"type"``, another format version, a
            malformed entry or an altered file; the message names the JSON path.
        SpecError: stored predicate or spec text that does not parse against ``predicates``.

    Example (``sc`` a scenario, ``result`` a ``SearchResult``)::

        policy = policy_from_json(result.to_json()["policy"], sc.game)
    """
    if not isinstance(data, Mapping) or data.get("type") not in POLICY_TYPES:
        check_policy_json(data, predicates)  # raises, naming what is wrong
    kind = data.get("type")
    if kind == "PathPolicy":
        return path_policy_from_json(data, predicates)
    if kind == "NashPolicy":
        return nash_policy_from_json(data, predicates)
    if kind == "TimedPolicy":
        from .baselines.common import TimedPolicy

        return TimedPolicy.from_json(data, predicates)
    raise ValueError(f"unknown policy type {kind!r}; expected PathPolicy, NashPolicy or TimedPolicy")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write JSON to ``path`` atomically (temporary file in the same folder, then rename).

    A reader never sees a half-written file, and a killed writer leaves the old file intact.

    Args:
        path: the target file; missing parent folders are created.
        data: a JSON-serializable object (e.g. ``SearchResult.to_json()``).

    Returns:
        ``path`` as a ``Path``.

    The file gets the permissions ``open`` would give it (0666 minus the umask).

    Raises:
        TypeError: ``data`` is not JSON-serializable (the target is left untouched).
        OSError: the folder cannot be created or written (the target is left untouched).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; the file gets the usual permissions
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target
