"""Lazily filled look-up tables of integer ids, shared by the learners (``learning``), the
verification (``nash.punishment``) and the candidate sources (``search``).

* ``PairTable``: any deterministic function of two ids (e.g. (memory id, state id) → joint
  action), a dense table filled lazily, a batch of missing pairs at a time.
* ``KeyTable``: the same for one int64 key of any size (sorted arrays of the keys seen).
* ``grow``: an array enlarged by capacity doubling (what the dense tables grow by).

None of these draws random numbers; they only replace dict look-ups by array indexing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["KeyTable", "PairTable", "grow"]

IntArray = npt.NDArray[np.int64]


def grow(array: np.ndarray, size: int, fill: float, axis: int = 0) -> np.ndarray:
    """``array`` enlarged along ``axis`` to at least ``size`` (capacity doubling), new cells = ``fill``."""
    have = array.shape[axis]
    if size <= have:
        return array
    shape = list(array.shape)
    shape[axis] = max(size, 2 * have, 16)
    out = np.full(shape, fill, dtype=array.dtype)
    out[tuple(slice(0, n) for n in array.shape)] = array
    return out


class PairTable:
    """f(i, j) ≥ 0 of two non-negative ids, tabulated: a dense int64 table (−1 = not yet known,
    capacity doubling) whose missing cells are filled by ``fill(i_ids, j_ids)`` — one call per
    batch, on the distinct missing pairs in ascending order of (i, j) — and never again.

    Args:
        fill: the values of f on arrays of distinct pairs (any sequence of ints ≥ 0).
    """

    def __init__(self, fill: Callable[[IntArray, IntArray], Sequence[int] | IntArray]) -> None:
        self.fill = fill
        self.table = np.full((0, 0), -1, dtype=np.int64)

    def __call__(self, rows: IntArray, cols: IntArray) -> IntArray:
        """f(rows[k], cols[k]) for every k."""
        try:  # (ids are ≥ 0: only a new id beyond the table raises; cheaper than checking max)
            out = self.table[rows, cols]
        except IndexError:
            table = grow(self.table, int(rows.max()) + 1, -1, axis=0)
            self.table = grow(table, int(cols.max()) + 1, -1, axis=1)
            out = self.table[rows, cols]
        if len(out) and out.min() < 0:
            missing = out < 0
            table = self.table
            width = table.shape[1]
            new_rows, new_cols = np.divmod(np.unique(rows[missing] * width + cols[missing]), width)
            table[new_rows, new_cols] = np.asarray(self.fill(new_rows, new_cols), dtype=np.int64)
            out = table[rows, cols]
        return out


class KeyTable:
    """f(key) of int64 keys, tabulated: the keys seen so far and their values in sorted arrays;
    missing keys are filled by ``fill(keys)`` (distinct, ascending; one call per batch).

    For keys too sparse for a dense ``PairTable`` (e.g. (memory, s, s') in mixed radix).
    """

    def __init__(self, fill: Callable[[IntArray], Sequence[int] | IntArray]) -> None:
        self.fill = fill
        self.keys = np.zeros(0, dtype=np.int64)
        self.values = np.zeros(0, dtype=np.int64)

    def __call__(self, keys: IntArray) -> IntArray:
        """f(keys[k]) for every k."""
        at = np.searchsorted(self.keys, keys)
        found = self.keys.take(at, mode="clip") == keys if len(self.keys) else np.zeros(len(keys), dtype=bool)
        if not found.all():
            new = np.unique(keys[~found])
            values = np.asarray(self.fill(new), dtype=np.int64)
            keys_all = np.concatenate([self.keys, new])
            order = np.argsort(keys_all, kind="stable")
            self.keys, self.values = keys_all[order], np.concatenate([self.values, values])[order]
            at = np.searchsorted(self.keys, keys)
        return self.values[at]
