"""The knapsack of the backup: which child options close a pair's deficits at the least welfare lost.

For an infeasible (node, joint action) pair with deficits d^j = max(θ^j, w − r^j) − E[J^j_{t+1}],
choosing option o at a child x' of probability p moves E[J^j_{t+1}] by p · (J^j(x', o) −
J^j(x', 0)) and the objective by p · (V(x', o) − V(x', 0)): a multiple-choice knapsack, solved by
single swaps (the cheapest one child that closes every deficit) and greedy swap rounds (best
deficit reduction per welfare lost), whichever loses less. Every item's edges and every edge's
candidates are contiguous, so each per-item choice is a segment reduction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .config import PlannerConfig

if TYPE_CHECKING:
    from .backup import Options

__all__ = ["repair", "rows_all"]


def rows_all(cond: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """``np.all(cond, axis=1)`` for a matrix with a few columns (one per agent), column by column:
    numpy's reduction along short rows costs more than the comparisons that made them."""
    out = cond[:, 0].copy()
    for j in range(1, cond.shape[1]):
        out &= cond[:, j]
    return out


def _rows_any(cond: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """``np.any(cond, axis=1)`` column by column (as ``rows_all``)."""
    out = cond[:, 0].copy()
    for j in range(1, cond.shape[1]):
        out |= cond[:, j]
    return out


def _segments(keys: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Start positions of the runs of equal values in the sorted array ``keys`` (non-empty)."""
    return np.concatenate([[0], np.nonzero(np.diff(keys))[0] + 1])


def _first_max(
    values: npt.NDArray[np.float64], starts: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Per segment (``starts``): the maximum and the position of its first occurrence (argmax's rule)."""
    best = np.maximum.reduceat(values, starts)
    seg = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(values))))
    pos = np.where(values == best[seg], np.arange(len(values)), len(values))
    return best, np.minimum.reduceat(pos, starts)


def repair(
    bad: npt.NDArray[np.int64],
    need: npt.NDArray[np.float64],
    trans: sp.csr_matrix,
    child: Options,
    config: PlannerConfig,
    basis: npt.NDArray[np.float64],
    scale: npt.NDArray[np.float64],
    objective_scale: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Close the deficits ``need`` (B, n) of infeasible pairs ``bad`` (B,) by reassigning child options.

    A swap on an edge of item b moves the constraint's expectation by ``scale[b]`` · p · (the change of
    ``basis``, the child values the constraints are kept on), and the objective by
    ``objective_scale[b]`` · p · (the change of the child's objective).

    Returns the welfare lost per item (inf where not repaired) and the (item, edge, option)
    reassignments of the repaired items (edges not listed keep option 0; an edge is an entry of
    ``trans``): each item's single swap or greedy rounds, whichever loses less (ties: the single swap).
    """
    swaps = _swaps(bad, trans, child, basis, scale, objective_scale)
    single = _single_swap(swaps, need)
    cur, rem, lost = _greedy_swaps(swaps, need, config.swap_rounds)
    greedy_loss = np.where(rows_all(rem <= 1e-12), lost, np.inf)
    use_single = single.loss <= greedy_loss
    result = np.where(use_single, single.loss, greedy_loss)
    items, edges, options = _assignments(
        swaps, single, use_single & np.isfinite(single.loss), cur, ~use_single & np.isfinite(greedy_loss)
    )
    return result, items, edges, options


@dataclass(frozen=True)
class _Swaps:
    """The items' edges and every edge's candidates: its child's canonical options (a copy of a smaller
    option has the same values and welfare, and would lose every tie to it), contiguous per edge."""

    owner: npt.NDArray[np.int64]  # (E,) the item of each edge
    starts: npt.NDArray[np.int64]  # (B,) the first edge of each item
    edges: npt.NDArray[np.int64]  # (E,) each edge's entry of the pair → child matrix
    edge: npt.NDArray[np.int64]  # (C,) the edge of each candidate
    option: npt.NDArray[np.int64]  # (C,) its child option
    gain: npt.NDArray[np.float64]  # (C, n) what it adds to the constrained expectations over option 0
    loss: npt.NDArray[np.float64]  # (C,) the welfare it loses over option 0
    edge_start: npt.NDArray[np.int64]  # (E,) each edge's first candidate (option 0)


def _swaps(
    bad: npt.NDArray[np.int64], trans: sp.csr_matrix, child: Options, basis: npt.NDArray[np.float64],
    scale: npt.NDArray[np.float64], objective_scale: npt.NDArray[np.float64],
) -> _Swaps:
    """The candidate swaps of the items ``bad`` (their edges are their rows of ``trans``)."""
    assert child.objective is not None and child.canon is not None
    lo, hi = trans.indptr[bad], trans.indptr[bad + 1]
    lens = hi - lo
    assert np.all(lens > 0)  # every (s, a) of M̃ has a successor
    owner = np.repeat(np.arange(len(bad)), lens)  # bad-pair position of each edge
    starts = np.cumsum(lens) - lens  # first edge of each item
    edges = np.arange(int(lens.sum())) - np.repeat(starts, lens) + np.repeat(lo, lens)
    ec, pr = trans.indices[edges], trans.data[edges]
    num_o = child.valid.shape[1]
    ce, co = np.nonzero(child.canon[ec] == np.arange(num_o)[None, :])  # candidates (edge, option), by edge
    cc = ec[ce]
    dv = (basis[cc, co, :] - basis[cc, :1, :][:, 0, :]) * pr[ce, None] * scale[owner[ce], None]  # gain over option 0
    dl = (child.objective[cc, 0] - child.objective[cc, co]) * pr[ce] * objective_scale[owner[ce]]  # welfare lost
    return _Swaps(owner, starts, edges, ce, co, dv, dl, _segments(ce))  # every edge has option 0 among its candidates


@dataclass(frozen=True)
class _Single:
    """Per item the least welfare one swap that closes every deficit loses (inf: none does), and per
    edge its best such swap (its loss and option)."""

    loss: npt.NDArray[np.float64]  # (B,)
    edge_loss: npt.NDArray[np.float64]  # (E,)
    edge_option: npt.NDArray[np.int64]  # (E,)


def _single_swap(swaps: _Swaps, need: npt.NDArray[np.float64]) -> _Single:
    """(a) One swap that closes every deficit at the least welfare (ties: the first edge and option)."""
    closes = rows_all(swaps.gain >= need[swaps.owner[swaps.edge]] - 1e-15) & np.isfinite(swaps.loss)
    single = np.where(closes, swaps.loss, np.inf)
    e_best, e_first = _first_max(-single, swaps.edge_start)
    e_best = -e_best
    return _Single(np.minimum.reduceat(e_best, swaps.starts), e_best, swaps.option[e_first])


def _greedy_swaps(
    swaps: _Swaps, need: npt.NDArray[np.float64], rounds: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(b) Greedy rounds over the current assignment (option 0 on every edge at first): each round,
    every item still short takes the swap of best deficit reduction per welfare lost. Returns each
    edge's current candidate, each item's deficits left and the welfare it lost."""
    cur = swaps.edge_start.copy()  # the current candidate of every edge (option 0)
    rem = need.copy()
    lost = np.zeros(len(need))
    for _ in range(rounds):
        active = _rows_any(rem > 1e-15)
        if not active.any():
            break
        best = _best_swaps(swaps, active, rem, cur)
        if best is None:
            break
        chosen, k_new = best
        b = swaps.owner[chosen]
        rem[b] -= swaps.gain[k_new] - swaps.gain[cur[chosen]]
        lost[b] += swaps.loss[k_new] - swaps.loss[cur[chosen]]
        cur[chosen] = k_new
    return cur, rem, lost


def _best_swaps(
    swaps: _Swaps, active: npt.NDArray[np.bool_], rem: npt.NDArray[np.float64], cur: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None:
    """Per active item that can still reduce its deficits: the edge of its best swap (the first best)
    and the candidate that edge takes; None when no item can."""
    ce, dv, dl, owner = swaps.edge, swaps.gain, swaps.loss, swaps.owner
    sub = np.nonzero(active[owner[ce]])[0]  # candidates of the active items' edges
    se = ce[sub]
    rem_c = rem[owner[se]]
    new_rem = rem_c - (dv[sub] - dv[cur[se]])
    reduction = np.maximum(rem_c, 0.0).sum(axis=1) - np.maximum(new_rem, 0.0).sum(axis=1)
    extra = dl[sub] - dl[cur[se]]
    score = np.where((reduction > 1e-15) & np.isfinite(dl[sub]), reduction / (np.maximum(extra, 0.0) + 1e-9), -np.inf)
    seg = _segments(se)
    e_score, e_pos = _first_max(score, seg)  # per active edge
    act_edges = se[seg]
    best_score, first = _first_max(e_score, _segments(owner[act_edges]))  # per active item: the first best edge
    keep = np.isfinite(best_score)
    if not keep.any():
        return None
    first = first[keep]
    return act_edges[first], sub[e_pos[first]]


def _assignments(
    swaps: _Swaps, single: _Single, by_single: npt.NDArray[np.bool_], cur: npt.NDArray[np.int64],
    by_greedy: npt.NDArray[np.bool_],
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The (item, edge, option) reassignments: the single swap of the items ``by_single`` (its first
    best edge) and the swapped edges of the greedy rounds of the items ``by_greedy``."""
    items: list[npt.NDArray[np.int64]] = []
    edges: list[npt.NDArray[np.int64]] = []
    options: list[npt.NDArray[np.int64]] = []
    if np.any(by_single):
        _, firsts = _first_max(-single.edge_loss, swaps.starts)
        firsts = firsts[by_single]
        items.append(swaps.owner[firsts])
        edges.append(swaps.edges[firsts])
        options.append(single.edge_option[firsts])
    if np.any(by_greedy):
        cur_o = swaps.option[cur]
        ge = np.nonzero(by_greedy[swaps.owner] & (cur_o > 0))[0]
        items.append(swaps.owner[ge])
        edges.append(swaps.edges[ge])
        options.append(cur_o[ge])
    if edges:
        return np.concatenate(items), np.concatenate(edges), np.concatenate(options)
    empty = np.zeros(0, dtype=np.int64)
    return empty, empty, empty
