"""The knapsack of the backup: which child options close a pair's deficits at the least welfare lost.

For an infeasible (node, joint action) pair with deficits d^j = max(θ^j, w − r^j) − E[J^j_{t+1}],
choosing option o at a child x' of probability p moves E[J^j_{t+1}] by p · (J^j(x', o) −
J^j(x', 0)) and the objective by p · (V(x', o) − V(x', 0)): a multiple-choice knapsack, solved by
single swaps (the cheapest one child that closes every deficit) and greedy swap rounds (best
deficit reduction per welfare lost), whichever loses less. Every item's edges and every edge's
candidates are contiguous, so each per-item choice is a segment reduction.
"""

from __future__ import annotations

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


def _first_max(values: npt.NDArray[np.float64], starts: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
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
    ``trans``). The candidates of an edge are its child's canonical options (a copy of a smaller
    option has the same values and welfare, and would lose every tie to it); an item's edges, and
    an edge's candidates, are contiguous, so every per-item choice is a segment reduction.
    """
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
    edge_start = _segments(ce)  # every edge has option 0 among its candidates
    num_b = len(bad)
    # (a) one swap that closes every deficit at the least welfare
    closes = rows_all(dv >= need[owner[ce]] - 1e-15) & np.isfinite(dl)
    single = np.where(closes, dl, np.inf)
    e_best, e_first = _first_max(-single, edge_start)
    e_best = -e_best
    e_arg = co[e_first]
    best_single = np.minimum.reduceat(e_best, starts)
    # (b) greedy rounds over the current assignment, on the edges of the items still short
    cur = edge_start.copy()  # the current candidate of every edge (option 0)
    rem = need.copy()
    lost = np.zeros(num_b)
    for _ in range(config.swap_rounds):
        active = _rows_any(rem > 1e-15)
        if not active.any():
            break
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
            break
        first = first[keep]
        chosen = act_edges[first]
        k_new = sub[e_pos[first]]
        b = owner[chosen]
        rem[b] -= dv[k_new] - dv[cur[chosen]]
        lost[b] += dl[k_new] - dl[cur[chosen]]
        cur[chosen] = k_new
    greedy_ok = rows_all(rem <= 1e-12)
    greedy_loss = np.where(greedy_ok, lost, np.inf)
    use_single = best_single <= greedy_loss
    result = np.where(use_single, best_single, greedy_loss)
    # assignments
    asg_items: list[npt.NDArray[np.int64]] = []
    asg_edges: list[npt.NDArray[np.int64]] = []
    asg_opts: list[npt.NDArray[np.int64]] = []
    sel = use_single & np.isfinite(best_single)
    if np.any(sel):
        # the edge achieving the single best for each selected item (the first one)
        _, firsts = _first_max(-e_best, starts)
        firsts = firsts[sel]
        asg_items.append(owner[firsts])
        asg_edges.append(edges[firsts])
        asg_opts.append(e_arg[firsts])
    gsel = ~use_single & np.isfinite(greedy_loss)
    if np.any(gsel):
        cur_o = co[cur]
        ge = np.nonzero(gsel[owner] & (cur_o > 0))[0]
        asg_items.append(owner[ge])
        asg_edges.append(edges[ge])
        asg_opts.append(cur_o[ge])
    if asg_edges:
        return result, np.concatenate(asg_items), np.concatenate(asg_edges), np.concatenate(asg_opts)
    empty = np.zeros(0, dtype=np.int64)
    return result, empty, empty, empty
