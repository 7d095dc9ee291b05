"""Plain JSON at the bottom layer: snapshots to and from JSON values, and atomic result files.

Snapshots become nested JSON lists and come back as nested tuples. No pickle anywhere.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["FORMAT_VERSION", "to_jsonable", "from_jsonable", "write_json_atomic"]

from .policy_schema import FORMAT_VERSION  # the ``"format"`` number written into serialized policies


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
