"""Plain JSON at the bottom layer: snapshots to and from JSON values, atomic result files, and
JSON files read with every failure naming the file.

Snapshots become nested JSON lists and come back as nested tuples. No pickle anywhere. A JSON
value nested more than ``MAX_JSON_DEPTH`` levels deep is refused wherever one is read (the
recursive code that walks records and policies stays far from Python's recursion limit).
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT_VERSION", "MAX_JSON_BYTES", "MAX_JSON_DEPTH", "JSONFileError", "check_json_depth", "json_depth_exceeds",
    "from_jsonable", "plain_number",
    "read_json_file", "to_jsonable", "write_json_atomic", "write_text_atomic",
]

from .policy_schema import FORMAT_VERSION  # the ``"format"`` number written into serialized policies

MAX_JSON_BYTES = 40_000_000
"""The largest JSON file read (40 MB): the largest built-in result, Gridworld φ5's with its
policy, is about 28 MB; a bigger file is refused before it is read."""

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


_LEAVES = frozenset({str, int, float, bool, type(None)})


def _children(item: Any) -> Any:
    """The items of a list, tuple or mapping (its values); None for anything else."""
    kind = type(item)
    if kind is dict:
        return item.values()
    if kind is list or kind is tuple:
        return item
    if kind in _LEAVES:
        return None
    if isinstance(item, Mapping):
        return item.values()
    return item if isinstance(item, (list, tuple)) else None


def json_depth_exceeds(obj: Any, limit: int = MAX_JSON_DEPTH) -> bool:
    """Whether lists, tuples and mappings in ``obj`` nest more than ``limit`` levels deep
    (walked level by level without recursion, so any depth is measured safely)."""
    level, depth = [obj], 0
    while level:
        below: list[Any] = []
        for item in level:
            items = _children(item)
            if items is None:
                continue
            if depth >= limit:
                return True
            below.extend(x for x in items if type(x) not in _LEAVES)
        level, depth = below, depth + 1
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
            folder or a special file, is larger than ``MAX_JSON_BYTES``, cannot be read, is not
            UTF-8 text, is not JSON, or nests more than ``MAX_JSON_DEPTH`` levels deep.
    """
    return _parse_json(_read_text(path, what), path, what)


def _read_text(path: str | os.PathLike[str], what: str) -> str:
    source = Path(path)
    if source.is_dir():
        raise JSONFileError(what, path, "is a folder, not a file")
    if not source.exists():
        raise JSONFileError(what, path, "does not exist")
    if not source.is_file():
        raise JSONFileError(what, path, "is a special file (a FIFO, device or socket), not a regular file")
    try:
        size = source.stat().st_size
        if size > MAX_JSON_BYTES:  # before reading: refused at once, not after seconds of parsing
            raise JSONFileError(what, path, f"is {size / 1e6:,.1f} MB, more than the {MAX_JSON_BYTES / 1e6:,.0f} MB a "
                                "record or policy may have (marl_spec.jsonio.MAX_JSON_BYTES)")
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
        OSError: the target is a folder or a special file (see ``write_text_atomic``), or its
            folder cannot be created or written, e.g. a full disk (the target is left untouched,
            no temporary file is left behind, and the error names the target).
    """
    text = json.dumps(data, indent=1, sort_keys=False, default=plain_number) + "\n"  # TypeError before any file
    return write_text_atomic(path, text)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, as ``write_json_atomic`` does.

    The temporary file sits beside the target (never in ``TMPDIR``) and is removed on any
    failure; a target that is a symbolic link is written through (the link stays). A target that
    exists and is not a regular file (a FIFO, a device such as /dev/null, a socket) is refused:
    renaming over it would replace it with a regular file.

    Raises:
        OSError: naming the target (``filename``): it is a folder or a special file, its folder
            cannot be created or written, or the disk is full.
    """
    target = Path(os.path.realpath(path)) if os.path.islink(path) else Path(path)
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", str(path))
    if target.exists() and not target.is_file():
        raise OSError(errno.EINVAL, "is a special file (a FIFO, device or socket), not a regular file: "
                      "refusing to replace it", str(path))
    tmp: str | None = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; the file gets the usual permissions
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    finally:
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)
    return Path(path)
