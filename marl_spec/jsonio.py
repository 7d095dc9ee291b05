"""Plain JSON at the bottom layer: snapshots to and from JSON values, atomic result files, and
JSON files read with every failure naming the file.

Snapshots become nested JSON lists and come back as nested tuples. No pickle anywhere. A JSON
value nested more than ``MAX_JSON_DEPTH`` levels deep is refused wherever one is read (the
recursive code that walks records and policies stays far from Python's recursion limit).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT_VERSION", "MAX_JSON_DEPTH", "JSONFileError", "check_json_depth", "json_depth_exceeds", "from_jsonable", "plain_number",
    "read_json_file", "to_jsonable", "write_json_atomic",
]

from .policy_schema import FORMAT_VERSION  # the ``"format"`` number written into serialized policies

MAX_JSON_DEPTH = 100
"""The deepest nesting of lists and objects accepted in a record or a policy (a game's states
are nested a few levels; a record adds a few more)."""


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


def plain_number(obj: Any) -> Any:
    """``json.dump``'s ``default``: a NumPy scalar as the Python number it holds; anything else
    is not JSON-serializable (``TypeError``)."""
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        return obj.item()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def json_depth_exceeds(obj: Any, limit: int = MAX_JSON_DEPTH) -> bool:
    """Whether lists, tuples and mappings in ``obj`` nest more than ``limit`` levels deep
    (walked without recursion, so any depth is measured safely)."""
    stack: list[tuple[Any, int]] = [(obj, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            children: Any = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        if depth >= limit:
            return True
        stack.extend((child, depth + 1) for child in children)
    return False


def check_json_depth(obj: Any, what: str, limit: int = MAX_JSON_DEPTH) -> None:
    """``ValueError`` naming ``what`` when ``obj`` nests more than ``limit`` levels deep."""
    if json_depth_exceeds(obj, limit):
        raise ValueError(f"{what} is nested more than {limit} levels deep")


class JSONFileError(ValueError):
    """A JSON file that cannot be used: ``path`` names it, ``reason`` says why (without the path)."""

    def __init__(self, what: str, path: str | os.PathLike[str], reason: str) -> None:
        self.path, self.reason = str(path), reason
        super().__init__(f"{what} {self.path!r} {reason}")


def read_json_file(path: str | os.PathLike[str], what: str = "JSON file") -> Any:
    """The JSON value in the file at ``path``.

    Raises:
        JSONFileError: (a ``ValueError``) naming ``what`` and the file: it does not exist, is a
            folder, cannot be read, is not UTF-8 text, is not JSON, or nests more than
            ``MAX_JSON_DEPTH`` levels deep.
    """
    return _parse_json(_read_text(path, what), path, what)


def _read_text(path: str | os.PathLike[str], what: str) -> str:
    source = Path(path)
    if source.is_dir():
        raise JSONFileError(what, path, "is a folder, not a file")
    if not source.is_file():
        raise JSONFileError(what, path, "does not exist")
    try:
        return source.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise JSONFileError(what, path, f"is not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x})") from None
    except OSError as exc:
        raise JSONFileError(what, path, f"cannot be read ({exc.strerror or exc})") from None


def _parse_json(text: str, path: str | os.PathLike[str], what: str) -> Any:
    deep = JSONFileError(what, path, f"is nested more than {MAX_JSON_DEPTH} levels deep")
    try:
        data = json.loads(text)
    except RecursionError:  # the decoder recurses per level: far deeper than MAX_JSON_DEPTH
        raise deep from None
    except ValueError as exc:
        raise JSONFileError(what, path, f"is not valid JSON ({exc})") from None
    if json_depth_exceeds(data):
        raise deep
    return data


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
            json.dump(data, fh, indent=1, sort_keys=False, default=plain_number)
            fh.write("\n")
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target
