"""Robust dynamic programming over the confidence sets: bounds on J_j and on j's best deviation.

Fix a joint policy π (any ``JointPolicy``: for the search's result, π ⋈ τ). On (★) of
``confidence``, the true P(s, a, ·) lies in C(s, a) for every pair of M̃. Two finite-horizon DPs
over nodes n = (s, m) (state, policy memory) and q (φ_j's reward-machine state before reading s):

    L_t(n, q)  = Σ_a π(a | n, t) · min_{P ∈ C(s, a)} Σ_{s'} P(s') L_{t+1}(n', δ(q, s))      (J_j from below)
    U_t(n, q)  = max_{a_j} Σ_{a₋ⱼ} π₋ⱼ(a₋ⱼ | n, t) · max_{P ∈ C(s, (a_j, a₋ⱼ))} Σ_{s'} P(s') U_{t+1}(n', δ(q, s))
    L_H(n, q) = U_H(n, q) = 1(δ(q, s) ∈ F)

with n' = (s', next_memory(m, s, a, s', t)): the memory reads the joint action actually played, so a
deviation triggers π's punishments exactly as in play. A policy may offer ``lumped_next_memories``
(``policy.LumpedNextMemories``; ``NashPolicy`` does): next memories in which memories that every
bound values alike are one node (after a deviation τ reads only the deviator's reward-machine
state), so fewer nodes give the same bounds. A builder may also say which rows lead to the same
successors (``RobustStep.row_body``): without pair weights each such body's min/max is solved once.
A cell's value is its successor's; the rest cell holds successors the earlier draws never showed
(states outside M̃ among them), so it is valued at the worst any state could be worth: for L the
smallest acceptance probability a run from δ(q, s) can have (1 only when every RM state reachable
from it accepts, else 0), for U the largest (0 only when no accepting RM state is reachable, else 1).

Each inner min/max is a linear program over a box intersected with the simplex; it is solved
exactly by the greedy rule (all cells at their lower bounds, the remaining mass to the best cells
first, up to their upper bounds), vectorized over all rows of a step.

On (★): L_0(root, q₀) ≤ J_j(π) and U_0(root, q₀) ≥ sup over j's deviations of J_j, since the true
model is one of the choices each min/max ranges over (choosing per step and node only widens the
range: the sets are rectangular). Hence ε̄ = max_j (U_j − L_j) ≥ ε_min(π).
"""

from __future__ import annotations

from array import array
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..arrays import ranges
from ..markov.empirical import EmpiricalGame
from ..policy import BatchedNextMemories, JointPolicy, LumpedNextMemories, TracksRewardMachines, memory_is_timeless
from ..spectrl.reward_machine import RewardMachine
from .confidence import ConfidenceSets

__all__ = [
    "AgentBounds", "NodeTable", "RobustProblem", "RobustStep", "compact_ids", "pair_expectations", "robust_bounds",
    "value_bounds_of_machine", "rows_of", "distinct_rows", "robust_rows", "l1_rows", "row_order",
]


@dataclass
class AgentBounds:
    """Agent j's robust bounds: ``on_policy`` ≤ J_j(π) and ``deviation`` ≥ sup_j-deviations J_j."""

    on_policy: float
    deviation: float
    pair_weight: npt.NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros(0))
    """Per pair of M̃, how much its confidence set widens ε̄_j, to first order (the occupancy of
    the row in the optimistic and pessimistic processes times the gap between the robust and the
    point-estimate expectation); used to decide where to sample next."""
    deviation_weight: npt.NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros(0))
    """The share of ``pair_weight`` that widens U_j alone (the optimistic best response's rows): where
    to sample when L_j is bounded otherwise (``rollout_bound``)."""

    @property
    def gain(self) -> float:
        """ε̄_j = U_j − L_j, clipped to [0, 1]."""
        return float(min(1.0, max(0.0, self.deviation - self.on_policy)))


def value_bounds_of_machine(rm: RewardMachine) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(lo, hi) per RM state q': bounds on the acceptance probability of any run read from q'.

    lo(q') = 1 when every state reachable from q' (in ≥ 1 transitions) accepts, else 0;
    hi(q') = 0 when none does, else 1.
    """
    table = np.asarray(rm.table)
    nq = rm.num_states
    acc = np.zeros(nq, dtype=bool)
    acc[list(rm.accepting)] = True
    reach = np.zeros((nq, nq), dtype=bool)
    for q in range(nq):
        reach[q, np.unique(table[q])] = True
    for _ in range(nq):  # transitive closure (|Q| is small)
        new = reach | ((reach.astype(np.int64) @ reach.astype(np.int64)) > 0)
        if np.array_equal(new, reach):
            break
        reach = new
    lo = np.array([1.0 if np.all(acc[reach[q]]) else 0.0 for q in range(nq)])
    hi = np.array([1.0 if np.any(acc[reach[q]]) else 0.0 for q in range(nq)])
    return lo, hi


class _Graph:
    """The nodes (s, m) reachable under π and every unilateral deviation, on the cells of C."""

    def __init__(self, model: EmpiricalGame, sets: ConfidenceSets, policy: JointPolicy) -> None:
        self.model, self.sets, self.policy = model, sets, policy
        self._batch = (
            policy.lumped_next_memories if isinstance(policy, LumpedNextMemories)
            else policy.next_memories if isinstance(policy, BatchedNextMemories) else None
        )
        self.ids: dict[int, int] = {}  # (memory id << 32 | s) → node id
        self._memory_ids: dict[Hashable, int] = {}  # memories interned: a nested memory is hashed once per row
        self._memories: list[Hashable] = []
        self._timeless = memory_is_timeless(policy)
        self._memo: dict[int, list[int]] = {}  # (n, a) → its cells' nodes, for rows with one next memory
        self.node_state: list[int] = []
        self.node_memory: list[Hashable] = []
        self.root = self.node(0, policy.initial_memory())
        self.num_a = model.num_joint_actions

    def _memory_id(self, m: Hashable) -> int:
        mid = self._memory_ids.get(m)
        if mid is None:
            mid = self._memory_ids[m] = len(self._memories)
            self._memories.append(m)
        return mid

    def _node_of(self, s: int, mid: int) -> int:
        key = (mid << 32) | s
        nid = self.ids.get(key)
        if nid is None:
            nid = self.ids[key] = len(self.node_state)
            self.node_state.append(s)
            self.node_memory.append(self._memories[mid])
        return nid

    def node(self, s: int, m: Hashable) -> int:
        """The id of node (s, m), new or not."""
        return self._node_of(s, self._memory_id(m))

    def successors(self, nid: int, memory: Hashable, joint: tuple[int, ...], a: int, t: int) -> list[int]:
        """The node of each cell of the row (n, a): (s', m') with m' the policy's next memory.

        Where the memory ignores t, the rows whose next memory is one for all cells (as once
        someone deviated) are kept per (n, a): such nodes recur in many layers."""
        key = nid * self.num_a + a
        if self._timeless:
            hit = self._memo.get(key)
            if hit is not None:
                return hit
        s = self.node_state[nid]
        pair = s * self.num_a + a
        cells = self.sets.cells[self.sets.ptr[pair] : self.sets.ptr[pair + 1]].tolist()
        states = self.model.states
        nexts = [states[c] for c in cells]
        if self._batch is not None:
            mems = self._batch(memory, states[s], joint, nexts, t)
        else:
            mems = [self.policy.next_memory(memory, states[s], joint, x, t) for x in nexts]
        if mems and mems.count(mems[0]) == len(mems):  # one next memory for every cell
            mid = self._memory_id(mems[0])
            out = [self._node_of(c, mid) for c in cells]
            if self._timeless:
                self._memo[key] = out
            return out
        return [self._node_of(c, self._memory_id(m2)) for c, m2 in zip(cells, mems)]


@dataclass
class RobustStep:
    """The rows of one step t: one per (node, joint action) that π or a unilateral deviation plays
    (a builder may leave out rows that no bound at the root reads, e.g. k's deviations after j's).

    A row's successors (its pair's cells and the node each leads to) are its *body*. Rows at
    different nodes can share one: after j's deviation every node with the same state s and the
    same δ(q_j, s) leads to the same ⊤ nodes. ``row_body`` says which body a row has (None: row r
    has body r), and the entry arrays list each body's entries once. Rows that share a body have
    the same pair, so the same robust expectation wherever they read the same value columns."""

    row_node: npt.NDArray[np.integer[Any]]  # node id of each row (int32 where ids fit, see _compact)
    row_pair: npt.NDArray[np.int64]  # s·|A| + a
    row_prob: npt.NDArray[np.float64]  # π(a | n, t) (0 off π's support)
    entry_ptr: npt.NDArray[np.int64]  # body b's entries are entry_ptr[b]:entry_ptr[b + 1]
    entry_node: npt.NDArray[np.integer[Any]]  # successor node per observed cell
    entry_cell: npt.NDArray[np.integer[Any]]  # index into the sets' cell arrays
    row_body: npt.NDArray[np.integer[Any]] | None = None  # body of each row (None: its own)
    body_rest: npt.NDArray[np.float64] | None = None  # (bodies, 3): rest lower, upper, frequency added
    # per body, for cells of its pair that the body leaves out (their masses join its rest cell)

    def bodies(self, rows: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """The body of each of ``rows``."""
        return rows if self.row_body is None else self.row_body[rows].astype(np.int64)

    @property
    def entries(self) -> int:
        """Σ over rows of their cells (each row counted with its body's entries)."""
        if self.row_body is None:
            return len(self.entry_node)
        return int(np.diff(self.entry_ptr)[self.row_body].sum())


@dataclass
class NodeTable:
    """Nodes (s, m) listed by a builder other than the forward pass (``RobustProblem.build``), e.g.
    π ⋈ τ's from VERIFYNASH's support graph (``support_problem``): what the DP reads of a graph."""

    policy: JointPolicy
    node_state: list[int]
    machine_states: npt.NDArray[np.int64]
    """(agents, nodes): per agent j, the state of ℛ_j each node's memory has read (before its state),
    what the policy's ``reward_machine_state(memory, j)`` would say."""
    root: int


def compact_ids(ids: npt.NDArray[np.int64]) -> npt.NDArray[Any]:
    """Node and cell ids in 32 bits where they fit (the steps are most of the DP's memory)."""
    return ids.astype(np.int32) if len(ids) == 0 or int(ids.max()) < 2**31 - 1 else ids


def rows_of(st: RobustStep, rows: npt.NDArray[np.int64]) -> tuple[RobustStep, npt.NDArray[np.int64]]:
    """The step restricted to ``rows``, each with its own copy of its body's entries (in order),
    and each kept entry's row in the restriction."""
    bodies = st.bodies(rows)
    lens = np.diff(st.entry_ptr)[bodies]
    ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
    idx = ranges(st.entry_ptr[bodies], lens)
    sub = RobustStep(st.row_node[rows], st.row_pair[rows], st.row_prob[rows], ptr, st.entry_node[idx], st.entry_cell[idx],
                     body_rest=None if st.body_rest is None else st.body_rest[bodies])
    return sub, np.repeat(np.arange(len(rows), dtype=np.int32), lens)


def distinct_rows(
    st: RobustStep, rows: npt.NDArray[np.int64], tag: npt.NDArray[np.int64] | None = None,
) -> tuple[RobustStep, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """``rows`` of ``st`` with one row per distinct (body, ``tag``): (that restriction, as
    ``rows_of`` gives it, each row standing for the first of ``rows`` with its body and tag; the
    row of the restriction that stands for each of ``rows``). ``tag`` ≥ 0 tells apart rows of one
    body that read different value columns."""
    if st.row_body is None:  # every row its own body: nothing to merge
        sub, entry_row = rows_of(st, rows)
        return sub, entry_row, np.arange(len(rows), dtype=np.int64)
    key = st.bodies(rows)
    if tag is not None and len(rows):
        key = key * (int(tag.max()) + 1) + tag
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    sub, entry_row = rows_of(st, rows[first])
    return sub, entry_row, inv.reshape(-1)


def _forward(graph: _Graph, horizon: int) -> tuple[list[npt.NDArray[np.int64]], list[RobustStep]]:
    model, policy = graph.model, graph.policy
    sizes = model.action_sizes
    num_a = graph.num_a
    joint_of = [tuple(int(x) for x in ja) for ja in model.joint_actions]  # index → tuple
    index_of = {ja: i for i, ja in enumerate(joint_of)}
    digits = [(int(np.prod(sizes[j + 1 :], dtype=np.int64)), int(n)) for j, n in enumerate(sizes)]  # (stride, |A_j|)
    unilateral = [[st * aj for aj in range(n)] for st, n in digits]  # j's digit's contributions to an index
    layers = [np.array([graph.root], dtype=np.int64)]
    steps: list[RobustStep] = []
    for t in range(horizon):
        row_node, row_pair, row_prob = [], [], []
        entries = array("q")  # successor nodes of all rows, flat (8 bytes each: steps hold millions)
        lens = array("q")
        nxt: set[int] = set()
        for nid in layers[t].tolist():
            s = graph.node_state[nid]
            m = graph.node_memory[nid]
            dist: dict[int, float] = {}
            for ja, pr in policy.action_distribution(m, model.states[s], t).items():
                if pr > 0:
                    a = index_of.get(ja)
                    dist[model.joint_action_index(ja) if a is None else a] = float(pr)
            # π's support first, then per agent j and per a₋ⱼ of the support (in order) every a_j
            joints = dict.fromkeys(dist, 0.0)
            for (stride, n_j), contrib in zip(digits, unilateral):
                seen: set[int] = set()
                for a in dist:
                    base = a - ((a // stride) % n_j) * stride
                    if base not in seen:
                        seen.add(base)
                        for c in contrib:
                            joints.setdefault(base + c, 0.0)
            s_row = s * num_a
            for a in joints:
                succ = graph.successors(nid, m, joint_of[a], a, t)
                row_node.append(nid)
                row_pair.append(s_row + a)
                row_prob.append(dist.get(a, 0.0))
                entries.extend(succ)
                lens.append(len(succ))
                nxt.update(succ)
        pairs = np.asarray(row_pair, dtype=np.int64)
        lens_a = np.frombuffer(lens, dtype=np.int64) if len(lens) else np.zeros(0, dtype=np.int64)
        ptr = np.concatenate([[0], np.cumsum(lens_a)]).astype(np.int64)
        cell = ranges(graph.sets.ptr[pairs], lens_a)
        succ_nodes = np.frombuffer(entries, dtype=np.int64) if len(entries) else np.zeros(0, dtype=np.int64)
        steps.append(RobustStep(
            compact_ids(np.asarray(row_node, dtype=np.int64)), pairs, np.asarray(row_prob, dtype=np.float64), ptr,
            compact_ids(succ_nodes), compact_ids(cell),
        ))
        del entries, lens
        layers.append(np.array(sorted(nxt), dtype=np.int64))
    return layers, steps


_CACHED_ENTRIES = 1 << 22
"""Up to this many cell entries, ``RobustProblem`` keeps every agent's deviation rows between calls
(forecasts reuse them); above it, each call rebuilds one agent's at a time."""

_CHUNK = 1 << 17
"""Rows × |Q| solved at once by ``robust_rows``: bounds its temporaries (about 25 arrays of that
many entries) on the largest steps."""


def pair_expectations(
    sets: ConfidenceSets, values: npt.NDArray[np.float64], rest_value: npt.NDArray[np.float64], *, maximize: bool,
) -> npt.NDArray[np.float64]:
    """Per pair i of M̃ and column q, max (``maximize``) or min over C(i) of Σ_{s'} P(s') v(s', q).

    ``values``: (|S̃|, |Q|), the value of each state of M̃ in each column; ``rest_value``: (|Q|,),
    what the rest cell (successors the cell-fixing draws never showed) is worth in each column.
    Returns (pairs, |Q|), pair index s·|A| + a: the same inner problem, on the same sets and with
    the same tighter-of-box-and-L1 rule, as every row of ``robust_bounds``."""
    n = sets.num_pairs
    values = np.asarray(values, dtype=np.float64)
    nq = values.shape[1]
    step = RobustStep(
        row_node=np.arange(n, dtype=np.int64), row_pair=np.arange(n, dtype=np.int64), row_prob=np.ones(n),
        entry_ptr=np.asarray(sets.ptr, dtype=np.int64), entry_node=np.asarray(sets.cells),
        entry_cell=np.arange(len(sets.cells), dtype=np.int64),
    )
    rest = np.broadcast_to(np.asarray(rest_value, dtype=np.float64).reshape(1, nq), (n, nq))
    robust, _, _ = robust_rows(
        step, sets, values[sets.cells], np.ascontiguousarray(rest), maximize=maximize, full=False)
    return robust


def robust_rows(
    step: RobustStep, sets: ConfidenceSets, values: npt.NDArray[np.float64], rest_value: npt.NDArray[np.float64], *, maximize: bool,
    full: bool = True,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per row and column q, min/max over C(pair) of Σ P(s') v(s', q): (robust, point estimate, chosen);
    ``_robust_block`` on blocks of consecutive rows (the same answer, less memory). ``full=False``:
    the robust values only (the other two are empty)."""
    nrows, nq = len(step.row_node), max(values.shape[1], 1)
    per_block = max(1, _CHUNK // nq)
    if nrows <= per_block:
        return _robust_block(step, sets, values, rest_value, maximize=maximize, full=full)
    parts = []
    for r0 in range(0, nrows, per_block):
        r1 = min(nrows, r0 + per_block)
        e0, e1 = int(step.entry_ptr[r0]), int(step.entry_ptr[r1])
        block = RobustStep(step.row_node[r0:r1], step.row_pair[r0:r1], step.row_prob[r0:r1], step.entry_ptr[r0 : r1 + 1] - e0,
                           step.entry_node[e0:e1], step.entry_cell[e0:e1],
                           body_rest=None if step.body_rest is None else step.body_rest[r0:r1])
        parts.append(_robust_block(block, sets, values[e0:e1], rest_value[r0:r1], maximize=maximize, full=full))
    return tuple(np.concatenate([part[k] for part in parts]) for k in range(3))  # type: ignore[return-value]


def _robust_block(
    step: RobustStep, sets: ConfidenceSets, values: npt.NDArray[np.float64], rest_value: npt.NDArray[np.float64], *, maximize: bool,
    full: bool = True,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per row and column q, min/max over C(pair) of Σ P(s') v(s', q): (robust, point estimate, chosen).

    ``values``: (entries, |Q|), the successor value of every observed cell entry; ``rest_value``:
    (rows, |Q|). The point estimate (the cells at their centres, the rest cell at the far end of
    [0, 1]) only sizes the robust gap that decides where to sample (it enters no bound); ``chosen`` (entries, |Q|) is the minimizing/maximizing distribution on the
    observed cells (the box's).
    """
    nrows = len(step.row_node)
    nq = values.shape[1]
    lens = np.diff(step.entry_ptr)
    row_of_entry = np.repeat(np.arange(nrows), lens)
    rest_lo, rest_hi, rest_fr = _rest_bounds(step, sets)
    lo1 = np.concatenate([sets.lower[step.entry_cell], rest_lo])
    hi1 = np.concatenate([sets.upper[step.entry_cell], rest_hi])
    rows1 = np.concatenate([row_of_entry, np.arange(nrows)])
    n_e = len(lo1)
    # flatten (entry, q) → one problem per (row, q): id row·|Q| + q (one column: the row itself)
    def per_column(x: npt.NDArray[Any]) -> npt.NDArray[Any]:
        return x if nq == 1 else np.repeat(x, nq)

    v = np.concatenate([values, rest_value]).ravel()
    rows = rows1 if nq == 1 else (rows1[:, None] * nq + np.arange(nq)[None, :]).ravel()
    lo = per_column(lo1)
    hi = per_column(hi1)
    n = nrows * nq
    base = np.bincount(rows, weights=lo * v, minlength=n)
    slack = per_column(1.0 - np.bincount(rows1, weights=lo1, minlength=nrows))
    order = row_order(rows, v, descending=maximize)  # values equal to rounding sort as ties, in any blocking
    r_sorted = rows[order]
    v_sorted = v[order]
    cap = (hi - lo)[order]
    cum = np.cumsum(cap)
    first = np.searchsorted(r_sorted, np.arange(n))  # (every row has its rest cell: no row is empty)
    before = cum - cap
    before -= before[first][r_sorted]
    take = np.clip(slack[r_sorted] - before, 0.0, cap)
    robust = base + np.bincount(r_sorted, weights=take * v_sorted, minlength=n)
    radius = sets.radius[step.row_pair] if sets.radius is not None else None
    # (an infinite radius is no constraint: rows without a finite one keep the box's value)
    if sets.freq is not None and sets.rest_freq is not None and radius is not None and np.isfinite(radius).any():
        freq = per_column(np.concatenate([sets.freq[step.entry_cell], rest_fr]))
        l1 = l1_rows(rows, v, freq, per_column(radius / 2.0), n, maximize=maximize)
        robust = np.minimum(robust, l1) if maximize else np.maximum(robust, l1)
    if not full:
        return robust.reshape(nrows, nq), np.zeros((0, nq)), np.zeros((0, nq))
    # the reference for the gap: the cells at their centres and the rest cell at the other end of
    # [0, 1] from its bound (1 to a deviator, 0 to J). Its true worth is unknown, so all of its mass
    # is looseness, and more cell-fixing draws are what removes it.
    mid1 = 0.5 * (lo1 + hi1)
    mid = per_column(mid1)
    v_ref = v.copy()
    v_ref[len(values) * nq :] = 0.0 if maximize else 1.0
    point = np.bincount(rows, weights=mid * v_ref, minlength=n) / np.repeat(
        np.maximum(np.bincount(rows1, weights=mid1, minlength=nrows), 1e-300), nq)
    chosen = lo.copy()
    chosen[order] += take
    return robust.reshape(nrows, nq), point.reshape(nrows, nq), chosen.reshape(n_e, nq)[: len(values)]


def _rest_bounds(step: RobustStep, sets: ConfidenceSets) -> tuple[npt.NDArray[np.float64], ...]:
    """Each row's rest cell (every row its own body): its pair's, with the masses of the cells the
    row's body leaves out added (``RobustStep.body_rest``): lower, upper, held-out frequency."""
    lo = sets.rest_lower[step.row_pair]
    hi = sets.rest_upper[step.row_pair]
    fr = sets.rest_freq[step.row_pair] if sets.rest_freq is not None else np.zeros(len(step.row_pair))
    if step.body_rest is None:
        return lo, hi, fr
    add = step.body_rest
    return np.minimum(1.0, lo + add[:, 0]), np.minimum(1.0, hi + add[:, 1]), fr + add[:, 2]


def row_order(rows: npt.NDArray[np.int64], v: npt.NDArray[np.float64], *, descending: bool) -> npt.NDArray[np.intp]:
    """The permutation ``np.lexsort((±np.round(v, 12), rows))``: by row, then by the value rounded to
    12 decimals (descending if asked), ties in input order. ``np.round(v, 12)`` is rint(v · 10¹²) / 10¹²,
    so the integers rint(v · 10¹²) have the same ties and order; packed under the row into one int64,
    a single stable sort gives the same permutation at a third of the cost of the two-key sort."""
    scaled = np.rint(v * 1e12)
    if len(rows) == 0 or int(rows.max()) >= 1 << 21 or float(np.abs(scaled).max()) >= 2.0**40:
        key = np.round(v, 12)
        return np.lexsort((-key if descending else key, rows))
    packed = (rows.astype(np.int64) << 41) + (-scaled if descending else scaled).astype(np.int64)
    return np.argsort(packed, kind="stable")


def l1_rows(
    rows: npt.NDArray[np.int64], v: npt.NDArray[np.float64], freq: npt.NDArray[np.float64], mass: npt.NDArray[np.float64],
    nrows: int, *, maximize: bool,
) -> npt.NDArray[np.float64]:
    """Per row, max (min) of Σ q v over {q in the simplex : ‖q − p̂‖₁ ≤ 2·mass}: move up to ``mass``
    from the worst (best) cells, in order, to the single best (worst) cell."""
    base = np.bincount(rows, weights=freq * v, minlength=nrows)
    # per row: worst first, the best last (ties as in _robust_block)
    order = row_order(rows, v, descending=not maximize)
    r_sorted = rows[order]
    last = np.r_[r_sorted[1:] != r_sorted[:-1], True]
    cap = np.where(last, 0.0, freq[order])  # the best cell gives nothing
    cum = np.cumsum(cap)
    first = np.searchsorted(r_sorted, np.arange(nrows))
    before = cum - cap
    before -= before[first][r_sorted]
    m = np.minimum(mass, 1.0)
    take = np.clip(m[r_sorted] - before, 0.0, cap)
    moved = np.bincount(r_sorted, weights=take, minlength=nrows)
    best = np.zeros(nrows)
    best[r_sorted[last]] = v[order][last]
    out = base + moved * best - np.bincount(r_sorted, weights=take * v[order], minlength=nrows)
    return np.where(np.isfinite(mass), out, np.inf if maximize else -np.inf)


@dataclass
class RobustProblem:
    """The part of the robust DP that depends on π and on the cells only (not on the bounds):
    the reachable nodes per step and their rows. ``robust_bounds`` can reuse it with other bounds
    on the same cells (e.g. projected ones, to decide where to sample). ``build`` finds the nodes by
    a forward pass over any joint policy; ``support_problem`` lists π ⋈ τ's from VERIFYNASH's
    support graph instead.

    Per step t, ``layers[t]`` (sorted node ids) must hold every node some row of step t − 1 leads
    to, and each of them must have rows at step t (t < H)."""

    model: EmpiricalGame
    graph: _Graph | NodeTable
    layers: list[npt.NDArray[np.int64]]
    steps: list[RobustStep]
    horizon: int

    _agent: dict[tuple[Any, ...], Any] = field(default_factory=dict, repr=False)
    _entries: int | None = field(default=None, repr=False)

    @property
    def entries(self) -> int:
        """Cell entries over all steps, each row's counted (``RobustStep.entries``): the size of one
        bound's work, per RM state, before rows that share a body are merged."""
        if self._entries is None:
            self._entries = int(sum(st.entries for st in self.steps))
        return self._entries

    def on_policy_rows(self, t: int) -> tuple[RobustStep, npt.NDArray[np.int64]]:
        """Step t restricted to π's own rows (π(a | n, t) > 0), with each entry's row; computed once."""
        key = ("on rows", t)
        out = self._agent.get(key)
        if out is None:
            st = self.steps[t]
            out = self._agent[key] = rows_of(st, np.flatnonzero(st.row_prob > 0))
        return out  # type: ignore[return-value]

    def on_policy_index(self, t: int) -> npt.NDArray[np.int64]:
        """π's own rows of step t (π(a | n, t) > 0), as indices into ``steps[t]``; computed once."""
        key = ("on index", t)
        out = self._agent.get(key)
        if out is None:
            out = self._agent[key] = np.flatnonzero(self.steps[t].row_prob > 0)
        return out  # type: ignore[return-value]

    def on_policy_distinct(
        self, t: int, tag: npt.NDArray[np.int64] | None, owner: Any, *, merge: bool = True,
    ) -> tuple[RobustStep, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """``distinct_rows`` of π's own rows of step t (``on_policy_index``), ``tag`` per node: one
        robust expectation per distinct body (and value column). ``owner`` (the reward machine the
        tags come from) keys the cache. Where every row has its own body, or with ``merge=False``,
        ``on_policy_rows`` (every row on its own)."""
        if self.steps[t].row_body is None or not merge:
            return (*self.on_policy_rows(t), np.arange(len(self.on_policy_index(t)), dtype=np.int64))
        return self._distinct(("on distinct", t, id(owner)), self.on_policy_index(t), t, tag, owner)

    def deviation_distinct(
        self, j: int, t: int, tag: npt.NDArray[np.int64] | None, owner: Any, *, merge: bool = True,
    ) -> tuple[RobustStep, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """``on_policy_distinct`` for the rows of ``deviation_index(j, t)``; where every row has its
        own body, or with ``merge=False``, ``deviation_rows``' restriction."""
        if self.steps[t].row_body is None or not merge:
            sub, entry_row, *_ = self.deviation_rows(j, t)
            return sub, entry_row, np.arange(len(sub.row_node), dtype=np.int64)
        return self._distinct(("deviation distinct", j, t, id(owner)), self.deviation_index(j, t)[0], t, tag, owner)

    def _distinct(self, key: Any, rows: npt.NDArray[np.int64], t: int, tag: npt.NDArray[np.int64] | None, owner: Any) -> tuple[Any, ...]:
        st = self.steps[t]
        hit = self._agent.get(key)
        if hit is not None and hit[0] is owner:  # (a reference to owner is kept: its id cannot be reused)
            return hit[1:]
        out = distinct_rows(st, rows, None if tag is None else tag[st.row_node[rows]])
        if self.entries <= _CACHED_ENTRIES:
            self._agent[key] = (owner, *out)
        return out

    def deviation_index(self, j: int, t: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any], npt.NDArray[Any], npt.NDArray[Any]]:
        """The rows of step t that agent j's deviations play (π₋ⱼ(a₋ⱼ | n, t) > 0), as indices into
        ``steps[t]``, and per such row π₋ⱼ(a₋ⱼ | n, t), a_j and the node's position in layer t."""
        key = ("deviation index", j, t)
        out = self._agent.get(key)
        if out is None:
            marg, aj, pos = self.agent_arrays(j, t)
            rows = np.flatnonzero(marg > 0)
            out = (rows, marg[rows], aj[rows], pos[rows])
            if self.entries <= _CACHED_ENTRIES:  # large problems rebuild them: n agents' copies do not fit
                self._agent[key] = out
        return out  # type: ignore[return-value]

    def deviation_rows(self, j: int, t: int) -> tuple[RobustStep, npt.NDArray[np.int64], npt.NDArray[Any], npt.NDArray[Any], npt.NDArray[Any]]:
        """Step t restricted to the rows agent j's deviations play (π₋ⱼ(a₋ⱼ | n, t) > 0): the step
        (each row with its own entries), each entry's row, and per row π₋ⱼ(a₋ⱼ | n, t), a_j and the
        node's position in layer t."""
        key = ("deviation rows", j, t)
        out = self._agent.get(key)
        if out is None:
            rows, marg, aj, pos = self.deviation_index(j, t)
            sub, entry_row = rows_of(self.steps[t], rows)
            out = (sub, entry_row, marg, aj, pos)
            if self.entries <= _CACHED_ENTRIES:
                self._agent[key] = out
        return out  # type: ignore[return-value]

    def agent_arrays(self, j: int, t: int) -> tuple[npt.NDArray[Any], ...]:
        """(π₋ⱼ marginal per row, a_j per row, the row's node position in layer t) for agent j at
        step t, over all rows of the step (not kept: ``deviation_rows`` keeps what it needs)."""
        st = self.steps[t]
        sizes = self.model.action_sizes
        num_a = self.model.num_joint_actions
        stride = int(np.prod(sizes[j + 1 :], dtype=np.int64))
        aj = ((st.row_pair % num_a) // stride) % sizes[j]
        return _others_marginal(st, j, sizes, num_a), aj, np.searchsorted(self.layers[t], st.row_node)

    @classmethod
    def build(
        cls, model: EmpiricalGame, sets: ConfidenceSets, policy: JointPolicy, *, horizon: int | None = None
    ) -> RobustProblem:
        h = int(model.horizon if horizon is None else horizon)
        graph = _Graph(model, sets, policy)
        layers, steps = _forward(graph, h)
        return cls(model, graph, layers, steps, h)


def robust_bounds(
    model: EmpiricalGame, sets: ConfidenceSets, policy: JointPolicy, machines: Sequence[RewardMachine], *,
    horizon: int | None = None, agents: Sequence[int] | None = None, problem: RobustProblem | None = None,
    weights: bool = True,
) -> list[AgentBounds]:
    """L_j ≤ J_j(π) and U_j ≥ sup over j's deviations of J_j, for every agent (module docstring).

    Args:
        model: M̃ (its states and joint actions index the sets).
        sets: the confidence sets of M̃'s pairs.
        policy: a ``JointPolicy`` over the model's agents (e.g. the search's π ⋈ τ).
        machines: ℛ_j per agent, in the model's agent order.
        horizon: H (default: the model's).
        agents: which agents to bound (default: all).
        problem: the nodes and rows of π on these cells, when already built.
        weights: whether to compute ``AgentBounds.pair_weight`` (where to sample next); without
            them (empty) the same bounds cost less.
    """
    if problem is None:
        problem = RobustProblem.build(model, sets, policy, horizon=horizon)
    node_state = np.asarray(problem.graph.node_state, dtype=np.int64)
    chosen = range(len(model.action_sizes)) if agents is None else agents
    return [_agent_bounds(problem, model, sets, machines[j], j, node_state, weights=weights) for j in chosen]


@dataclass(frozen=True)
class _Columns:
    """The value table's columns of agent j's pass.

    Attributes:
        q_after: (nodes, columns): the RM state after reading the node's state, per column.
        succ_col: (nodes, columns): the column a successor's value is read in.
        root_col: the root's column (ℛ_j's initial state, or the one tracked column).
        tag: per node, the column its rows read (one tracked column), or None: rows of one body
            read the same columns only then.
    """

    q_after: npt.NDArray[np.int64]
    succ_col: npt.NDArray[np.int64]
    root_col: int
    tag: npt.NDArray[np.int64] | None


def _columns(graph: _Graph | NodeTable, rm: RewardMachine, j: int, labels: npt.NDArray[np.int64]) -> _Columns:
    """A column per RM state q (the value from (n, q)), or one column when the policy tracks ℛ_j:
    the q_j the node's memory has read (``_tracked_states``)."""
    table = np.asarray(rm.table, dtype=np.int64)
    cols = _tracked_states(graph, rm, j)
    if cols is None:
        q_after = table[:, labels].T  # (nodes, |Q|): δ(q, s)
        return _Columns(q_after, q_after, rm.initial, None)  # a successor's value is read in column δ(q, s)
    q_after = table[cols, labels][:, None]  # (nodes, 1): δ(q_j(n), s)
    return _Columns(q_after, np.zeros_like(q_after), 0, q_after[:, 0])


def _agent_bounds(
    problem: RobustProblem, model: EmpiricalGame, sets: ConfidenceSets, rm: RewardMachine, j: int,
    node_state: npt.NDArray[np.int64], *, weights: bool,
) -> AgentBounds:
    """Agent j's L_j and U_j by the backward pass over the steps, and its pair weights (``weights``)."""
    graph, horizon = problem.graph, problem.horizon
    columns = _columns(graph, rm, j, rm.labels_of(model.states)[node_state])
    acc = np.zeros(rm.num_states)
    acc[list(rm.accepting)] = 1.0
    lo_q, hi_q = value_bounds_of_machine(rm)
    lower = acc[columns.q_after].copy()  # L_H, U_H
    upper = lower.copy()
    kept: list[tuple[Any, ...]] = [()] * horizon
    dev_rows: list[tuple[Any, ...]] = [()] * horizon  # per step, the rows of j's best actions (built as the pass goes)
    # Rows that share a body are solved once only when no sampling follows (weights=False): the merge
    # changes the rounding of the blocks' cumulative sums in the last bits, and the pair weights rank
    # best responses compared to 12 decimals, so with weights every row is solved on its own (the
    # sums of the forward pass's rows, whichever builder listed the graph).
    merge = not weights
    for t in range(horizon - 1, -1, -1):
        new_lower, on_policy = _lower_step(problem, sets, rm, columns, lower, lo_q, t, merge=merge, weights=weights)
        new_upper, deviation = _upper_step(problem, sets, rm, columns, upper, hi_q, j, model.action_sizes[j], t,
                                           merge=merge, weights=weights)
        lower, upper = new_lower, new_upper
        if weights:
            dev_rows[t], kept[t] = _kept_for_weights(on_policy, deviation)
    nc = columns.q_after.shape[1]
    w_on, w_dev = (
        _pair_weights(problem, dev_rows, kept, columns.succ_col, graph.root, columns.root_col, len(graph.node_state),
                      nc)
        if weights else (np.zeros(0), np.zeros(0))
    )
    del dev_rows, kept
    root, col = graph.root, columns.root_col
    return AgentBounds(float(lower[root, col]), float(upper[root, col]), w_on + w_dev, w_dev)


def _lower_step(
    problem: RobustProblem, sets: ConfidenceSets, rm: RewardMachine, columns: _Columns,
    lower: npt.NDArray[np.float64], lo_q: npt.NDArray[np.float64], t: int, *, merge: bool, weights: bool,
) -> tuple[npt.NDArray[np.float64], tuple[Any, ...]]:
    """L_t from L_{t+1}: π's rows, the worst distribution in each set (once per distinct row); and,
    with ``weights``, the rows' gaps (point − robust) and minimizing distributions in single precision."""
    full_step = problem.steps[t]
    rows = problem.on_policy_index(t)
    st, entry_row, inv = problem.on_policy_distinct(t, columns.tag, rm, merge=merge)
    succ = lower[st.entry_node[:, None], columns.succ_col[st.row_node][entry_row]]
    rob, pt, p_on = robust_rows(st, sets, succ, lo_q[columns.q_after[st.row_node]], maximize=False, full=weights)
    new_lower = np.zeros_like(lower)
    np.add.at(new_lower, full_step.row_node[rows], full_step.row_prob[rows, None] * rob[inv])
    if not weights:
        return new_lower, ()
    # (every row solved on its own: st is ``on_policy_rows(t)``, inv the identity)
    return new_lower, ((pt - rob).astype(np.float32), p_on.astype(np.float32))


def _upper_step(
    problem: RobustProblem, sets: ConfidenceSets, rm: RewardMachine, columns: _Columns,
    upper: npt.NDArray[np.float64], hi_q: npt.NDArray[np.float64], j: int, n_j: int, t: int, *, merge: bool,
    weights: bool,
) -> tuple[npt.NDArray[np.float64], tuple[Any, ...]]:
    """U_t from U_{t+1}: the rows j's deviations play, the best distribution in each set, the best a_j;
    and, with ``weights``, what the weights' forward pass needs of them."""
    layer = problem.layers[t]
    _, marg, aj, pos = problem.deviation_index(j, t)
    st, entry_row, inv = problem.deviation_distinct(j, t, columns.tag, rm, merge=merge)
    succ = upper[st.entry_node[:, None], columns.succ_col[st.row_node][entry_row]]
    rob, pt, p_dev = robust_rows(st, sets, succ, hi_q[columns.q_after[st.row_node]], maximize=True, full=weights)
    del succ
    qa = np.zeros((len(layer), n_j, columns.q_after.shape[1]))
    np.add.at(qa, (pos, aj), marg[:, None] * rob[inv])
    new_upper = np.zeros_like(upper)
    new_upper[layer] = qa.max(axis=1)
    if not weights:
        return new_upper, ()
    return new_upper, (qa, st, entry_row, marg, aj, pos, rob, pt, p_dev)


def _kept_for_weights(
    on_policy: tuple[Any, ...], deviation: tuple[Any, ...]
) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """What step t keeps for the weights' forward pass, in single precision (they only rank pairs), and
    of the deviation rows only those whose a_j is j's best for some q: (dev_rows[t], kept[t])."""
    gap_on, p_on = on_policy
    qa, st, entry_row, marg, aj, pos, rob, pt, p_dev = deviation
    choice = np.round(qa, 12).argmax(axis=1)  # (layer, |Q|); ties (to rounding) to the first a_j
    best = np.flatnonzero((aj[:, None] == choice[pos]).any(axis=1))
    dev_rows = (*rows_of(st, best), marg[best], aj[best], pos[best])  # (st: ``deviation_rows(j, t)``'s)
    kept = (gap_on, (rob - pt)[best].astype(np.float32), choice, p_on,
            p_dev[np.isin(entry_row, best)].astype(np.float32))
    return dev_rows, kept


def _tracked_states(graph: _Graph | NodeTable, rm: RewardMachine, j: int) -> npt.NDArray[np.int64] | None:
    """Per node, the q_j its memory has read (before its state), when the policy tracks ℛ_j itself
    (``reward_machine_state(memory, j)``, with this very machine): then only that column of the
    value table is ever read from the root, and the DP keeps one column instead of |Q_j|."""
    policy = graph.policy
    if not isinstance(policy, TracksRewardMachines) or j >= len(policy.machines):
        return None
    mine = policy.machines[j]
    if mine.initial != rm.initial or set(mine.accepting) != set(rm.accepting) or not np.array_equal(
            np.asarray(mine.table), np.asarray(rm.table)):
        return None
    if isinstance(graph, NodeTable):
        return np.asarray(graph.machine_states[j], dtype=np.int64)
    read = policy.reward_machine_state
    return np.fromiter((read(m, j) for m in graph.node_memory), dtype=np.int64, count=len(graph.node_memory))


def _others_marginal(st: RobustStep, j: int, sizes: Sequence[int], num_a: int) -> npt.NDArray[np.float64]:
    """Per row, π₋ⱼ(a₋ⱼ | n, t) of the row's a₋ⱼ at the row's node (0 off π's support)."""
    stride = int(np.prod(sizes[j + 1 :], dtype=np.int64))
    a = st.row_pair % num_a
    others = a - ((a // stride) % sizes[j]) * stride  # the joint action index with j's digit zeroed
    key = st.row_node.astype(np.int64) * num_a + others
    on = st.row_prob > 0
    uniq, inv = np.unique(key[on], return_inverse=True)
    sums = np.bincount(inv, weights=st.row_prob[on], minlength=len(uniq))
    pos = np.searchsorted(uniq, key)
    hit = (pos < len(uniq)) & (uniq[np.minimum(pos, len(uniq) - 1)] == key)
    return np.where(hit, sums[np.minimum(pos, len(uniq) - 1)], 0.0)


def _pair_weights(
    problem: RobustProblem, dev_rows: list[tuple[Any, ...]], kept: list[tuple[Any, ...]],
    q_next: npt.NDArray[np.int64], root: int, q0: int, n_nodes: int, nq: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Σ over rows of (occupancy × robust gap), per pair, for L_j and for U_j: π's run under the
    minimizing distributions for L_j, the optimistic best response under the maximizing ones for
    U_j (mass a row sends to its rest cell leaves M̃ and is not followed)."""
    model = problem.model
    weight = np.zeros(model.num_states * model.num_joint_actions)
    weight_dev = np.zeros_like(weight)
    occ_on = np.zeros((n_nodes, nq))
    occ_dev = np.zeros((n_nodes, nq))
    occ_on[root, q0] = occ_dev[root, q0] = 1.0
    for t in range(problem.horizon):
        gap_on, gap_dev, choice, p_on, p_dev = kept[t]
        on_st, on_entry_row = problem.on_policy_rows(t)
        dev_st, dev_entry_row, marg, aj, pos = dev_rows[t]
        on_q, dev_q = q_next[on_st.row_node], q_next[dev_st.row_node]
        new_on = np.zeros_like(occ_on)
        new_dev = np.zeros_like(occ_dev)
        for q in range(nq):
            w_on = occ_on[on_st.row_node, q] * on_st.row_prob
            w_dev = occ_dev[dev_st.row_node, q] * marg * (aj == choice[pos, q])
            np.add.at(weight, on_st.row_pair, w_on * gap_on[:, q])
            np.add.at(weight_dev, dev_st.row_pair, w_dev * gap_dev[:, q])
            np.add.at(new_on, (on_st.entry_node, on_q[:, q][on_entry_row]), w_on[on_entry_row] * p_on[:, q])
            np.add.at(new_dev, (dev_st.entry_node, dev_q[:, q][dev_entry_row]), w_dev[dev_entry_row] * p_dev[:, q])
        occ_on, occ_dev = new_on, new_dev
    return weight, weight_dev
