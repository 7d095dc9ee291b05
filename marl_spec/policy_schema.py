"""The schema of a policy's JSON, its format version and its seal.

Every policy file names its ``"type"`` (PathPolicy, NashPolicy, TimedPolicy), its ``"format"``
(``FORMAT_VERSION``) and carries a ``"checksum"``: the SHA-256 of its canonical JSON. Loading
checks, in this order, the version, the shape and types of every entry (probabilities finite,
non-negative and summing to 1, action indices inside the game's action spaces, the agents
those of the game), then the checksum, so a file changed by hand or by a bad disk is refused
instead of silently yielding another policy. Every error is a ``PolicyFormatError`` naming the
JSON path of the offending entry, e.g. ``policy.punishments[1][7][3][0][1]``.
"""

from __future__ import annotations

import contextvars
import hashlib
import json
import math
from collections.abc import Hashable, Mapping
from typing import Any, Protocol, runtime_checkable

from .errors import PolicyFormatError

__all__ = [
    "FORMAT_VERSION", "POLICY_TYPES", "PROBABILITY_TOLERANCE", "StateValidation", "check_policy_json",
    "register_schema", "seal",
]


@runtime_checkable
class StateValidation(Protocol):
    """A game that can tell its states from other values: every state a loaded policy holds is
    passed through ``validate_state`` (a policy resealed with states the game does not have is
    refused)."""

    def validate_state(self, state: Any) -> Hashable:
        """``state`` as the game's snapshot; ``ValueError`` when it is not one of its states."""
        ...

FORMAT_VERSION = 2
"""Version 2 added the checksum; files of other versions are refused."""
POLICY_TYPES = ["PathPolicy", "NashPolicy", "TimedPolicy"]
"""The policy types with a schema (``register_schema`` adds one)."""
PROBABILITY_TOLERANCE = 1e-6
"""How far from 1 the probabilities of one distribution may sum."""


def _digest(data: Mapping[str, Any]) -> str:
    body = {k: v for k, v in data.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_plain)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(obj: Any) -> Any:
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON-serializable: {type(obj).__name__}")


def seal(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``"format"`` and its ``"checksum"`` set (called by every policy's ``to_json``)."""
    data["format"] = FORMAT_VERSION
    data.pop("checksum", None)
    data["checksum"] = _digest(data)
    return data


# --- primitive checks ----------------------------------------------------------------------


def _fail(path: str, expected: str, got: Any) -> PolicyFormatError:
    shown = repr(got)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    return PolicyFormatError(path, f"{path}: expected {expected}, got {shown}")


def _obj(value: Any, path: str, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(path, "a JSON object", value)
    for key in keys:
        if key not in value:
            raise PolicyFormatError(f"{path}.{key}", f"{path}.{key}: missing")
    return value


def _list(value: Any, path: str, length: int | None = None) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(path, "a list" if length is None else f"a list of {length}", value)
    if length is not None and len(value) != length:
        raise _fail(path, f"a list of {length}", value)
    return value


def _int(value: Any, path: str, low: int = 0, high: int | None = None) -> int:
    """An int in [low, high) (booleans refused)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value >= high):
        rng = f"an integer >= {low}" if high is None else f"an integer in {low}..{high - 1}"
        raise _fail(path, rng, value)
    return value


def _bool(value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(path, "true or false", value)
    return value


def _prob(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not 0 <= value <= 1:
        raise _fail(path, "a probability in [0, 1]", value)
    return float(value)


_STATES_SEEN: contextvars.ContextVar[list[tuple[Any, str]] | None] = contextvars.ContextVar("states_seen", default=None)
"""The states met by the check running in this context, with their JSON paths (checked against
the game once the whole policy's shape is known)."""


def _state(value: Any, path: str) -> None:
    """A snapshot: a number, string, null, or nested lists of those (tuples once loaded)."""
    seen = _STATES_SEEN.get()
    if seen is not None:
        seen.append((value, path))
    stack = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, list):
            stack.extend((x, f"{where}[{i}]") for i, x in enumerate(item))
        elif isinstance(item, float) and not math.isfinite(item):
            raise _fail(where, "a finite number in a state", item)
        elif item is not None and not isinstance(item, (int, float, str)):
            raise _fail(where, "a state (numbers, strings and lists)", item)


def _actions(value: Any, path: str, sizes: list[int] | None, n: int) -> None:
    _list(value, path, n)
    for i, a in enumerate(value):
        _int(a, f"{path}[{i}]", 0, None if sizes is None else sizes[i])


def _distribution(value: Any, path: str, sizes: list[int] | None, n: int) -> None:
    """[[joint action, probability], ...]: distinct actions, probabilities summing to 1."""
    _list(value, path)
    if not value:
        raise _fail(path, "a non-empty distribution", value)
    seen: set[tuple[int, ...]] = set()
    total = 0.0
    for k, entry in enumerate(value):
        _list(entry, f"{path}[{k}]", 2)
        _actions(entry[0], f"{path}[{k}][0]", sizes, n)
        key = tuple(entry[0])
        if key in seen:
            raise _fail(f"{path}[{k}][0]", "each joint action once", entry[0])
        seen.add(key)
        total += _prob(entry[1], f"{path}[{k}][1]")
    if abs(total - 1.0) > PROBABILITY_TOLERANCE:
        raise PolicyFormatError(path, f"{path}: probabilities sum to {total:.9g}, not 1")


def _unique_key(seen: set[str], key: Any, path: str) -> None:
    text = json.dumps(key, sort_keys=True)
    if text in seen:
        raise _fail(path, "each table key once", key)
    seen.add(text)


# --- the game's side ------------------------------------------------------------------------


def _game_facts(predicates: Any) -> tuple[list[str] | None, list[int] | None, int | None]:
    """(agents, action sizes, horizon) of the game when ``predicates`` is a game, else Nones."""
    agents = getattr(predicates, "possible_agents", None)
    if agents is None:
        return None, None, None
    agents = [str(a) for a in agents]
    sizes: list[int] | None = None
    space_of = getattr(predicates, "action_space", None)
    if callable(space_of):
        try:
            sizes = [int(space_of(a).n) for a in predicates.possible_agents]
        except (AttributeError, TypeError, KeyError, ValueError):
            sizes = None
    horizon = getattr(predicates, "horizon", None)
    return agents, sizes, horizon if isinstance(horizon, int) and not isinstance(horizon, bool) else None


def _agents(value: Any, path: str, game_agents: list[str] | None) -> list[str]:
    _list(value, path)
    if not value or not all(isinstance(a, str) for a in value) or len(set(value)) != len(value):
        raise _fail(path, "a non-empty list of distinct agent names", value)
    if game_agents is not None and list(value) != game_agents:
        raise PolicyFormatError(path, f"{path}: the policy is for agents {value}, the game has {game_agents}")
    return value


def _specs(value: Any, path: str, n: int) -> None:
    _list(value, path, n)
    for i, text in enumerate(value):
        if not isinstance(text, str):
            raise _fail(f"{path}[{i}]", "spec text", text)


# --- the three policy types -----------------------------------------------------------------


def _check_path_policy(data: Any, path: str, facts: tuple[Any, Any, Any]) -> None:
    d = _obj(data, path, ("agents", "joint_actions", "active", "path", "default", "edges"))
    agents = _agents(d["agents"], f"{path}.agents", facts[0])
    n, sizes = len(agents), facts[1]
    joint = _list(d["joint_actions"], f"{path}.joint_actions")
    if not joint:
        raise _fail(f"{path}.joint_actions", "a non-empty list", joint)
    for i, a in enumerate(joint):
        _actions(a, f"{path}.joint_actions[{i}]", sizes, n)
    m = len(joint)
    active = _list(d["active"], f"{path}.active")
    for i, a in enumerate(active):
        if a not in agents:
            raise _fail(f"{path}.active[{i}]", f"one of the agents {agents}", a)
    vertices = _list(d["path"], f"{path}.path")
    if not vertices:
        raise _fail(f"{path}.path", "a non-empty path", vertices)
    width = len(vertices[0]) if isinstance(vertices[0], list) and len(vertices[0]) <= n else n
    for i, v in enumerate(vertices):  # product vertices over the active agents (or all of them)
        _list(v, f"{path}.path[{i}]", width)
        for j, u in enumerate(v):
            _int(u, f"{path}.path[{i}][{j}]")
    _int(d["default"], f"{path}.default", 0, m)
    edges = _list(d["edges"], f"{path}.edges", len(vertices) - 1)
    for z, edge in enumerate(edges):
        where = f"{path}.edges[{z}]"
        e = _obj(edge, where, ("monitor", "success", "table"))
        _prob(e["success"], f"{where}.success")
        mon = _obj(e["monitor"], f"{where}.monitor", ("predicates", "tracks", "stay"))
        preds = _list(mon["predicates"], f"{where}.monitor.predicates")
        for i, text in enumerate(preds):
            if text is not None and not isinstance(text, str):
                raise _fail(f"{where}.monitor.predicates[{i}]", "predicate text or null", text)
        k = len(preds)
        tracks = _list(mon["tracks"], f"{where}.monitor.tracks")
        for i, tr in enumerate(tracks):
            tw = f"{where}.monitor.tracks[{i}]"
            t = _obj(tr, tw, ("agent", "safe1", "safe2", "target", "post", "allow_zero"))
            if set(t) != {"agent", "safe1", "safe2", "target", "post", "allow_zero"}:
                raise _fail(tw, "exactly agent, safe1, safe2, target, post, allow_zero", sorted(t))
            if t["agent"] not in agents:
                raise _fail(f"{tw}.agent", f"one of the agents {agents}", t["agent"])
            for key in ("safe1", "target", "post"):
                _int(t[key], f"{tw}.{key}", 0, k)
            if t["safe2"] is not None:
                _int(t["safe2"], f"{tw}.safe2", 0, k)
            _bool(t["allow_zero"], f"{tw}.allow_zero")
        if mon["stay"] is not None:
            _int(mon["stay"], f"{where}.monitor.stay", 0, k)
        seen: set[str] = set()
        for i, row in enumerate(_list(e["table"], f"{where}.table")):
            rw = f"{where}.table[{i}]"
            _list(row, rw, 3)
            _state(row[0], f"{rw}[0]")
            _list(row[1], f"{rw}[1]", len(tracks) if tracks else None)
            for j, bits in enumerate(row[1]):
                _int(bits, f"{rw}[1][{j}]")
            _unique_key(seen, row[:2], rw)
            _int(row[2], f"{rw}[2]", 0, m)


def _check_nash_policy(data: Any, path: str, facts: tuple[Any, Any, Any]) -> None:
    d = _obj(data, path, ("path_policy", "specs", "punishments", "all_pure"))
    inner = check_policy_json(d["path_policy"], path=f"{path}.path_policy", facts=facts)
    if inner not in DETERMINISTIC_TYPES:
        raise _fail(f"{path}.path_policy.type", " or ".join(DETERMINISTIC_TYPES), inner)
    agents = d["path_policy"]["agents"]
    n, sizes, horizon = len(agents), facts[1], facts[2]
    _specs(d["specs"], f"{path}.specs", n)
    tables = _list(d["punishments"], f"{path}.punishments", n)
    pure = True
    for j, table in enumerate(tables):
        others = None if sizes is None else [s for i, s in enumerate(sizes) if i != j]
        seen: set[str] = set()
        for r, row in enumerate(_list(table, f"{path}.punishments[{j}]")):
            rw = f"{path}.punishments[{j}][{r}]"
            _list(row, rw, 4)
            _int(row[0], f"{rw}[0]", 0, horizon)
            _state(row[1], f"{rw}[1]")
            _int(row[2], f"{rw}[2]")
            _unique_key(seen, row[:3], rw)
            _distribution(row[3], f"{rw}[3]", others, n - 1)
            pure = pure and len(row[3]) == 1
    if _bool(d["all_pure"], f"{path}.all_pure") != pure:
        raise PolicyFormatError(f"{path}.all_pure", f"{path}.all_pure: says {d['all_pure']}, the punishment tables say {pure}")


def _check_timed_policy(data: Any, path: str, facts: tuple[Any, Any, Any]) -> None:
    d = _obj(data, path, ("agents", "specs", "timed", "default", "table"))
    agents = _agents(d["agents"], f"{path}.agents", facts[0])
    n, sizes, horizon = len(agents), facts[1], facts[2]
    _specs(d["specs"], f"{path}.specs", n)
    timed = _bool(d["timed"], f"{path}.timed")
    _actions(d["default"], f"{path}.default", sizes, n)
    seen: set[str] = set()
    for r, row in enumerate(_list(d["table"], f"{path}.table")):
        rw = f"{path}.table[{r}]"
        _list(row, rw, 4)
        if timed:
            _int(row[0], f"{rw}[0]", 0, horizon)
        elif row[0] is not None:
            raise _fail(f"{rw}[0]", "null (the policy is not timed)", row[0])
        _state(row[1], f"{rw}[1]")
        _list(row[2], f"{rw}[2]", n)
        for i, q in enumerate(row[2]):
            _int(q, f"{rw}[2][{i}]")
        _unique_key(seen, row[:3], rw)
        _distribution(row[3], f"{rw}[3]", sizes, n)


_CHECKS = {"PathPolicy": _check_path_policy, "NashPolicy": _check_nash_policy, "TimedPolicy": _check_timed_policy}
DETERMINISTIC_TYPES = ["PathPolicy"]
"""The types a ``NashPolicy`` may carry as its π (deterministic finite-state candidates)."""


def register_schema(kind: str, check: Any, *, deterministic: bool = False) -> None:
    """Add the schema check ``check(data, path, facts)`` of a policy type (``deterministic``: a
    candidate that π ⋈ τ may carry). ``facts`` is (agents, action sizes, horizon) of the game,
    each None when unknown; ``check`` raises ``PolicyFormatError`` naming the JSON path."""
    _CHECKS[kind] = check
    if kind not in POLICY_TYPES:
        POLICY_TYPES.append(kind)
    if deterministic and kind not in DETERMINISTIC_TYPES:
        DETERMINISTIC_TYPES.append(kind)


def primitives() -> Any:
    """The primitive checks (``_obj``, ``_list``, ``_int``, ``_agents``, ``_actions``, ``_state``,
    ``_fail``) for a schema registered from another module."""
    import types

    return types.SimpleNamespace(
        obj=_obj, list=_list, int=_int, agents=_agents, actions=_actions, state=_state, fail=_fail,
    )


def check_policy_json(
    data: Any, predicates: Any = None, *, path: str = "policy", facts: tuple[Any, Any, Any] | None = None,
    expected: str | None = None,
) -> str:
    """Check a policy's JSON before it is loaded; returns its type.

    Args:
        data: the policy's JSON object.
        predicates: the game (its agents, action spaces and horizon are checked) or a registry.
        path: the JSON path of ``data`` in messages.

    Raises:
        PolicyFormatError: the first entry that is wrong, by its JSON path.
    """
    if facts is None:
        facts = _game_facts(predicates)
    if _STATES_SEEN.get() is not None or not isinstance(predicates, StateValidation):
        return _check_policy_json(data, path, facts, expected)
    token = _STATES_SEEN.set([])
    try:
        kind = _check_policy_json(data, path, facts, expected)
        _check_states(predicates, _STATES_SEEN.get() or [])
    finally:
        _STATES_SEEN.reset(token)
    return kind


def _check_states(game: StateValidation, states: list[tuple[Any, str]]) -> None:
    """Each distinct state of a policy is a state of ``game`` (as the game writes it)."""
    checked: set[str] = set()
    for value, where in states:
        key = json.dumps(value, sort_keys=True)
        if key in checked:
            continue
        checked.add(key)
        state = _as_tuples(value)
        try:
            normal = game.validate_state(state)
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise PolicyFormatError(where, f"{where}: not a state of the game ({_short(str(exc))})") from None
        if normal != state:
            raise PolicyFormatError(
                where, f"{where}: not a state of the game as it writes them (it reads {_short(repr(normal))})"
            )


def _as_tuples(value: Any) -> Any:
    """Nested JSON lists as nested tuples (a snapshot as the game holds it), without recursion."""
    if not isinstance(value, list):
        return value
    out: list[Any] = []
    stack: list[tuple[list[Any], int, list[Any]]] = [(value, 0, out)]
    while stack:
        source, i, target = stack.pop()
        if i == len(source):
            if stack:
                stack[-1][2].append(tuple(target))
            continue
        stack.append((source, i + 1, target))
        item = source[i]
        if isinstance(item, list):
            stack.append((item, 0, []))
        else:
            target.append(item)
    return tuple(out)


def _short(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _check_policy_json(data: Any, path: str, facts: tuple[Any, Any, Any], expected: str | None) -> str:
    if not isinstance(data, Mapping):
        raise _fail(path, "a policy JSON object", data)
    kind = data.get("type")
    if not isinstance(kind, (str, type(None))):
        raise _fail(f"{path}.type", expected or " or ".join(POLICY_TYPES), kind)
    if kind is None and "policy" in data and "algorithm" in data:
        raise PolicyFormatError(f"{path}.type", f"{path}.type: missing; this is a whole result file, pass its \"policy\" entry")
    if kind not in _CHECKS or (expected is not None and kind != expected):
        want = expected or " or ".join(POLICY_TYPES)
        raise _fail(f"{path}.type", want, kind)
    version = data.get("format")
    # 2.0 and true are no version number
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        raise PolicyFormatError(
            f"{path}.format",
            f"{path}.format: this marl_spec reads policy format {FORMAT_VERSION}, the file has {version!r}"
            + ("; rerun the search to write it again" if isinstance(version, int) and not isinstance(version, bool) else ""),
        )
    _CHECKS[kind](data, path, facts)
    checksum = data.get("checksum")
    try:
        actual = _digest(data)
    except (TypeError, ValueError) as exc:
        raise PolicyFormatError(path, f"{path}: not plain JSON ({exc})") from None
    if checksum != actual:
        raise PolicyFormatError(
            f"{path}.checksum",
            f"{path}.checksum: does not match the content; the policy was edited or corrupted after it was written",
        )
    return str(kind)
