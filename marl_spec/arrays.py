"""Array helpers shared by several modules."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["ranges", "unique_rows", "unique_bounded"]


def unique_rows(a: npt.ArrayLike) -> tuple[np.ndarray, npt.NDArray[np.int64]]:
    """The distinct rows of a 2-D array in lexicographic order, and each row's index among them.

    The same answer as ``np.unique(a, axis=0, return_inverse=True)``, computed with a lexsort
    and element-wise comparisons only. ``np.unique(axis=0)`` compares rows as structured
    scalars, and numpy turns an exception raised inside that comparison (a Ctrl-C's
    ``KeyboardInterrupt``) into an unrelated ``TypeError``; plain ufuncs let it through.
    """
    arr = np.asarray(a)
    if arr.ndim != 2:
        raise ValueError(f"unique_rows expects a 2-D array, got shape {arr.shape}")
    n, width = arr.shape
    if n == 0 or width == 0:
        return arr[: min(n, 1)], np.zeros(n, dtype=np.int64)
    order = np.lexsort(arr.T[::-1])  # first column is the primary key
    ordered = arr[order]
    first = np.ones(n, dtype=bool)
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


def ranges(starts: npt.ArrayLike, lens: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """The concatenated index ranges starts[k] … starts[k] + lens[k] − 1 (e.g. the entries of rows
    k of a CSR-like ``ptr`` layout: ``ranges(ptr[rows], ptr[rows + 1] − ptr[rows])``)."""
    starts, lens = np.asarray(starts), np.asarray(lens)
    total = int(lens.sum())
    offsets = np.cumsum(lens) - lens
    return np.arange(total, dtype=np.int64) + np.repeat(starts - offsets, lens)


def unique_bounded(keys: npt.NDArray[np.int64], bound: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """``np.unique(keys, return_inverse=True)`` (the sorted distinct keys, each key's index among them)
    for non-negative integer keys below ``bound``: by a table of the ``bound`` values where it is no
    larger than a few times the keys (no sort), else by ``np.unique`` itself."""
    keys = np.asarray(keys, dtype=np.int64)
    if bound > 4 * len(keys) + 1024:
        distinct, inverse = np.unique(keys, return_inverse=True)
        return distinct, np.asarray(inverse, dtype=np.int64).reshape(-1)
    seen = np.zeros(bound, dtype=bool)
    seen[keys] = True
    distinct = np.flatnonzero(seen)
    position = np.empty(bound, dtype=np.int64)
    position[distinct] = np.arange(len(distinct), dtype=np.int64)
    return distinct.astype(np.int64), position[keys]

