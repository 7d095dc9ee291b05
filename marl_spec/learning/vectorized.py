"""Building blocks of the vectorized tabular learners (edge Q-learning, MAQRM).

* ``collision_update``: one batch of Q-learning updates, several of which may hit the same
  entry (two lockstep episodes in the same (state, action) at the same step);
  ``stacked_collision_update`` the same for several learners' tables at once (MAQRM's agents).
* ``MonitorTable``: an ``EdgeMonitor`` tabulated over integer ids — monitor states and
  feature bitmasks are interned, and (monitor id, bits id) → next monitor id is a dense
  table filled lazily by calling the Python monitor the first time a pair is seen.
* ``IndexedMonitor``: the same on simulator state ids — each state's features computed once
  (through the caller's feature cache, which keeps a ``{state: bits}`` dict for ``PathPolicy``),
  (monitor id, state id) → next monitor id a dense, lazily filled table.
* ``first_argmax``: argmax over each row (lowest index on ties) and the row maxima in one reduction.
* ``MonitorBank``: the ``IndexedMonitor``s of several edges on one id space (a global id per
  (edge, monitor state)), so that episodes of several edges step in one array operation.
* ``RowIndex``: (state id, monitor id) → Q-table row, rows allocated on first visit.

None of these draws random numbers; they only replace dict look-ups by array indexing (with the
lazily filled tables of ``marl_spec.tables``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from ..graph.product import EdgeMonitor
from ..tables import PairTable, grow
from ..types import EnvState

__all__ = ["IndexedMonitor", "first_argmax", "MonitorBank", "MonitorTable", "RowIndex", "collision_update",
           "stacked_collision_update"]

IntArray = npt.NDArray[np.int64]


def collision_update(table: npt.NDArray[np.float64], rows: IntArray, actions: IntArray,
                     targets: npt.NDArray[np.float64], alpha: float, scratch: IntArray | None = None) -> None:
    """Q(row, a) ←α target for a batch; colliding entries get c sequential updates towards their mean.

    c updates Q ← Q + α(T_j − Q) applied one after the other give
    Q ← (1 − α)^c Q + α Σ_j (1 − α)^{c−j} T_j, which depends on their order; averaged over a
    uniformly random order every T_j has the same weight, i.e. Q ← Q + (1 − (1 − α)^c)(T̄ − Q),
    the rule applied here (exact when the targets agree).

    ``scratch``: an int array of at least ``table.size`` entries to work in (its contents do not
    matter; one is allocated when it is missing or too small).
    """
    n = len(rows)
    flat = table.reshape(-1)
    keys = rows * table.shape[1] + actions
    # group equal keys without sorting: every key's representative is the last batch position
    # that wrote it into a scratch array (only positions written are read back)
    if scratch is None or len(scratch) < flat.size:
        scratch = np.empty(flat.size, dtype=np.intp)
    scratch[keys] = np.arange(n)
    rep = scratch[keys]
    counts = np.bincount(rep, minlength=n)
    lead = np.flatnonzero(counts)
    if len(lead) == n:
        flat[keys] += alpha * (targets - flat[keys])
        return
    mean = np.bincount(rep, weights=targets, minlength=n)[lead] / counts[lead]
    rate = 1.0 - (1.0 - alpha) ** counts[lead]
    uniq = keys[lead]
    flat[uniq] += rate * (mean - flat[uniq])


def stacked_collision_update(table: npt.NDArray[np.float64], rows: IntArray, actions: IntArray,
                             targets: npt.NDArray[np.float64], alpha: float, scratch: IntArray | None = None) -> None:
    """``collision_update(table[i], rows[i], actions[i], targets[i], alpha)`` for every learner i
    at once, with the same result bit for bit.

    ``table`` has shape (learners, rows, actions); ``rows``, ``actions`` and ``targets`` have shape
    (learners, batch). As in ``collision_update``, a learner none of whose updates collide takes
    Q ← Q + α(T − Q), and a learner with a collision takes Q ← Q + (1 − (1 − α)^c)(T̄ − Q) on every
    entry it updates (c = 1 included, where 1 − (1 − α) may differ from α in the last bit).
    ``scratch``: as in ``collision_update``, for ``table.size`` entries.
    """
    learners, n = rows.shape
    flat = table.reshape(-1)
    keys = ((np.arange(learners)[:, None] * table.shape[1] + rows) * table.shape[2] + actions).reshape(-1)
    if scratch is None or len(scratch) < flat.size:
        scratch = np.empty(flat.size, dtype=np.intp)
    scratch[keys] = np.arange(learners * n)
    rep = scratch[keys]
    counts = np.bincount(rep, minlength=learners * n)
    lead = np.flatnonzero(counts)
    if len(lead) == learners * n:
        flat[keys] += alpha * (targets.reshape(-1) - flat[keys])
        return
    collided = (counts.reshape(learners, n) == 0).any(axis=1)  # a position overwritten by a later one
    c = counts[lead]
    mean = np.bincount(rep, weights=targets.reshape(-1), minlength=learners * n)[lead] / c
    rate = np.where(collided[lead // n], 1.0 - (1.0 - alpha) ** c, alpha)
    uniq = keys[lead]
    flat[uniq] += rate * (mean - flat[uniq])


def first_argmax(values: npt.NDArray[np.float64]) -> tuple[IntArray, npt.NDArray[np.float64]]:
    """(argmax of each row, lowest index on ties; max of each row) of a 2-D array: one reduction,
    the maxima read back at the argmaxes."""
    best = values.argmax(axis=1)
    return best, values.reshape(-1).take(np.arange(0, values.size, values.shape[1]) + best)


class MonitorTable:
    """An ``EdgeMonitor`` over integer ids (pure: it depends on the monitor only).

    Attributes:
        states: monitor states (tuples) by monitor id.
        bits: feature bitmasks by bits id.
        status: ``EdgeStatus`` value per monitor id (int8 array, valid up to ``len(states)``).
        start: monitor id of ``start_bits(bits)`` per bits id.
    """

    def __init__(self, monitor: EdgeMonitor) -> None:
        self.monitor = monitor
        self.states: list[tuple[int, ...]] = []
        self._state_ids: dict[tuple[int, ...], int] = {}
        self.bits: list[int] = []
        self._bits_ids: dict[int, int] = {}
        self.status = np.zeros(0, dtype=np.int8)
        self.start = np.zeros(0, dtype=np.int64)
        self._next = PairTable(self._step_pairs)  # (monitor id, bits id) → monitor id

    def monitor_id(self, m: tuple[int, ...]) -> int:
        """The id of monitor state ``m`` (interned on first sight)."""
        mid = self._state_ids.get(m)
        if mid is None:
            mid = self._state_ids[m] = len(self.states)
            self.states.append(m)
            self.status = grow(self.status, mid + 1, 0)
            self.status[mid] = int(self.monitor.status(m))
        return mid

    def bits_id(self, bits: int) -> int:
        """The id of feature bitmask ``bits`` (interned on first sight, with its start monitor state)."""
        bid = self._bits_ids.get(bits)
        if bid is None:
            bid = self._bits_ids[bits] = len(self.bits)
            self.bits.append(bits)
            self.start = grow(self.start, bid + 1, -1)
            self.start[bid] = self.monitor_id(self.monitor.start_bits(bits))
        return bid

    def step(self, mids: IntArray, bids: IntArray) -> IntArray:
        """Next monitor ids after reading states with bits ids ``bids`` from monitor ids ``mids``."""
        return self._next(mids, bids)

    def _step_pairs(self, mids: IntArray, bids: IntArray) -> list[int]:
        step_bits, states, bits = self.monitor.step_bits, self.states, self.bits
        return [self.monitor_id(step_bits(states[m], bits[b])) for m, b in zip(mids.tolist(), bids.tolist())]


class IndexedMonitor:
    """An ``EdgeMonitor`` read on simulator state ids: start / next monitor ids per state id.

    Every state's features are computed once (``features``, which may fill the caller's
    ``{state: bits}`` cache); (monitor id, state id) → next monitor id is a dense table filled
    lazily through the ``MonitorTable``, so a step of many slots is one array look-up.

    Attributes:
        table: the underlying ``MonitorTable`` (``table.states``: monitor states by id).
    """

    def __init__(self, monitor: EdgeMonitor, state_of: Callable[[int], EnvState], features: Callable[[EnvState], int]) -> None:
        self.table = MonitorTable(monitor)
        self.state_of = state_of
        self.features = features
        self._bits = np.full(0, -1, dtype=np.int64)  # state id → bits id
        self._next = PairTable(lambda m, s: self.table.step(m, self.bits_ids(s)))  # (monitor id, state id) → monitor id

    @property
    def status(self) -> npt.NDArray[np.int8]:
        """``EdgeStatus`` value per monitor id (read it after ``start``/``step``, which may add ids)."""
        return self.table.status

    def bits_ids(self, sids: IntArray) -> IntArray:
        """Bits ids (of ``table``) of the states ``sids``."""
        if len(sids) == 0:
            return sids
        top = int(sids.max())
        if top >= len(self._bits):
            self._bits = grow(self._bits, top + 1, -1)
        out = self._bits[sids]
        missing = out < 0
        if missing.any():
            for sid in np.unique(sids[missing]).tolist():
                self._bits[sid] = self.table.bits_id(self.features(self.state_of(sid)))
            out = self._bits[sids]
        return out

    def start(self, sids: IntArray) -> IntArray:
        """Monitor ids after reading the first state of a segment, per state id."""
        bids = self.bits_ids(sids)
        return self.table.start[bids]

    def step(self, mids: IntArray, sids: IntArray) -> IntArray:
        """Monitor ids after reading the states ``sids`` from monitor ids ``mids``."""
        return self._next(mids, sids)


class MonitorBank:
    """The monitors of several edges (one ``IndexedMonitor`` each) on one id space: every (edge,
    monitor id) gets a global id on first sight, so slots of different edges start and step in
    one look-up (``PairTable``s over (edge, state id) and (global id, state id)).

    Attributes:
        monitors: the edges' monitors, by edge index.
        owner, local: edge index and the edge's own monitor id of every global id.
        status: ``EdgeStatus`` value per global id (read it after ``start``/``step``).
    """

    def __init__(self, monitors: Sequence[IndexedMonitor]) -> None:
        self.monitors = list(monitors)
        self.owner = np.zeros(0, dtype=np.int64)
        self.local = np.zeros(0, dtype=np.int64)
        self.status = np.zeros(0, dtype=np.int8)
        self._count = 0
        self._ids = [np.full(0, -1, dtype=np.int64) for _ in self.monitors]  # edge → local id → global id
        self._start = PairTable(self._start_pairs)
        self._next = PairTable(self._step_pairs)

    def start(self, edges: IntArray, sids: IntArray) -> IntArray:
        """Global ids after reading the first state of a segment of edge ``edges[k]`` at ``sids[k]``."""
        return self._start(edges, sids)

    def step(self, gids: IntArray, sids: IntArray) -> IntArray:
        """Global ids after reading the states ``sids`` from global ids ``gids``."""
        return self._next(gids, sids)

    def _global(self, edge: int, local: IntArray) -> IntArray:
        ids = self._ids[edge]
        if len(local) and int(local.max()) >= len(ids):
            ids = self._ids[edge] = grow(ids, int(local.max()) + 1, -1)
        fresh = np.unique(local[ids[local] < 0])
        if len(fresh):
            first = self._count
            self._count += len(fresh)
            ids[fresh] = np.arange(first, self._count)
            self.owner = grow(self.owner, self._count, -1)
            self.local = grow(self.local, self._count, -1)
            self.status = grow(self.status, self._count, 0)
            self.owner[first : self._count] = edge
            self.local[first : self._count] = fresh
            self.status[first : self._count] = self.monitors[edge].status[fresh]
        return ids[local]

    def _start_pairs(self, edges: IntArray, sids: IntArray) -> IntArray:
        out = np.empty(len(sids), dtype=np.int64)
        for edge in np.unique(edges).tolist():
            at = edges == edge
            out[at] = self._global(edge, self.monitors[edge].start(sids[at]))
        return out

    def _step_pairs(self, gids: IntArray, sids: IntArray) -> IntArray:
        out = np.empty(len(sids), dtype=np.int64)
        owner = self.owner[gids]
        for edge in np.unique(owner).tolist():
            at = owner == edge
            out[at] = self._global(edge, self.monitors[edge].step(self.local[gids[at]], sids[at]))
        return out


class RowIndex:
    """(state id, monitor id) → row of the Q-table ``q`` (``width`` columns), allocated on first
    sight with Q = 0 (as a missing dict entry reads).

    Attributes:
        q: the Q-table (may be reallocated by ``rows``: read it after calling).
        best, best_value: argmax_a Q(row, a) (lowest index on ties) and max_a Q(row, a) per
            row, kept up to date by ``update`` (a row changes only there), so that greedy
            actions and targets are look-ups instead of reductions over the actions.
        state, monitor: state id and monitor id of every row.
    """

    def __init__(self, width: int) -> None:
        self.rows = PairTable(self._allocate)
        """``rows(sids, mids)``: the rows of the pairs (sids[j], mids[j]), new ones allocated."""
        self.q = np.zeros((1024, width))
        self.best = np.zeros(1024, dtype=np.int64)
        self.best_value = np.zeros(1024)
        self._scratch = np.empty(self.q.size, dtype=np.intp)
        self.state: list[int] = []
        self.monitor: list[int] = []

    def _allocate(self, sids: IntArray, mids: IntArray) -> IntArray:
        first = len(self.state)
        self.state.extend(sids.tolist())
        self.monitor.extend(mids.tolist())
        if len(self.state) > len(self.q):
            self.q = grow(self.q, len(self.state), 0.0)
            self.best = grow(self.best, len(self.state), 0)
            self.best_value = grow(self.best_value, len(self.state), 0.0)
            self._scratch = np.empty(self.q.size, dtype=np.intp)
        return np.arange(first, len(self.state))

    def update(self, rows: IntArray, actions: IntArray, targets: npt.NDArray[np.float64], alpha: float) -> None:
        """``collision_update`` of Q, then ``best``/``best_value`` of the rows it touched (each once)."""
        collision_update(self.q, rows, actions, targets, alpha, self._scratch)
        at = self._scratch[: len(self.q)]  # (the same trick: one representative position per row)
        at[rows] = np.arange(len(rows))
        touched = rows[at[rows] == np.arange(len(rows))]
        self.best[touched], self.best_value[touched] = first_argmax(self.q.take(touched, axis=0))
