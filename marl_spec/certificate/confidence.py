"""Confidence sets for the transitions of M̃ that hold for every estimated pair at once.

Each estimated pair (s, a) of BFS-ESTIMATE (Alg. 5) carries a set C(s, a) of distributions with

    Pr[ P(s, a, ·) ∈ C(s, a) for every pair ever estimated ] ≥ 1 − p.                      (★)

**Cells.** A pair's draws come in two parts: its earlier draws fix the *cells* — one per successor
they showed, plus one *rest* cell for every successor they did not (states never seen included) —
and its last batch, the *held-out* draws, is counted per cell. Given the earlier draws, the
held-out draws are i.i.d. from P(s, a, ·), so the partition is fixed before they are drawn. (With
cells taken from the same draws that count them, the outcomes seen would be selected by the very
counts that estimate them, and no per-cell interval would be valid.)

**Per cell.** The held-out count of a cell is Binomial(n_h, P(cell)); its two-sided Clopper-Pearson
interval [l, u] at level 1 − δ_cell is exact (conservative for every P(cell)), and, unlike a
Hoeffding or L1 ball, shrinks like log(1/δ)/n on the (many) nearly deterministic pairs rather than
like sqrt(log(1/δ)/n). On pairs with many cells the union over cells makes boxes loose, so each pair
also gets the L1 ball of Weissman et al. (2003) around the held-out frequencies p̂ on the same cells,
‖q − p̂‖₁ ≤ r with Pr[‖p̂ − P‖₁ ≥ r] ≤ (2^k − 2) e^{−n r²/2} (k cells, the rest included). Both hold
at once (each gets half of the pair's failure probability), so the robust DP may use whichever is
tighter row by row: C(s, a) = box ∩ simplex, or L1 ball ∩ simplex.

**Failure split (the union bound).** Pair (s, a) has the label k = s·|A| + a + 1, fixed when state s
is discovered, i.e. before any draw of the pair. A pair's total sample count is one of the
``levels`` declared before any draw (K for a fixed K; base·growth^i for adaptive estimation).
The failure probability of label k at level i, side and cell is

    δ_k      = max( p / (2 · max_pairs),  p / 2 · 1 / (2^j (j+1) (j+2)) ),   j = ⌊log₂ k⌋
               (the second term alone for k > max_pairs),
    δ_cell   = δ_k / |levels| / 2 / (2 · number of cells),     δ_L1 = δ_k / |levels| / 2.

Σ_k p/(2·max_pairs) ≤ p/2 over the at most ``max_pairs`` labels BFS-ESTIMATE can assign (its state
budget times |A|), and Σ_k 1/(2^j (j+1)(j+2)) = Σ_j 1/((j+1)(j+2)) = 1, so Σ_k δ_k ≤ p however
many pairs a run happens to estimate; summing over levels, cells and sides gives (★). The first
term suits large games, the second small ones; the maximum keeps the better of the two.

Because (★) is a statement about the samples alone, it holds for every policy simultaneously: a
policy chosen from the same samples (the search's candidate) is covered as well as one fixed in
advance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.special import betainccinv, betaincinv

from ..arrays import ranges
from ..markov.empirical import EmpiricalGame

__all__ = ["ConfidenceSets", "confidence_sets", "projected_sets", "label_failure", "clopper_pearson", "CertificateUnavailable"]

METHOD = (
    "cells fixed by earlier draws, masses from held-out draws; per pair the tighter of a Clopper-Pearson box "
    "and a Weissman L1 ball; union bound over pairs, levels, cells and sides"
)
"""The confidence method, as reported in certificates."""


class CertificateUnavailable(ValueError):
    """The estimate cannot carry a certificate (e.g. it kept no held-out draws)."""


def label_failure(label: npt.NDArray[np.int64] | int, p: float, max_pairs: int | None) -> npt.NDArray[np.float64]:
    """δ_k for pair labels k ≥ 1 (module docstring): Σ_k δ_k ≤ p over all labels."""
    k = np.asarray(label, dtype=np.float64)
    j = np.floor(np.log2(k))
    epoch = p / 2.0 / (np.exp2(j) * (j + 1.0) * (j + 2.0))
    if max_pairs is None:
        return np.asarray(2.0 * epoch)  # the epoch split alone: Σ_k p / (2^j (j+1)(j+2)) = p
    return np.where(k <= max_pairs, np.maximum(p / (2.0 * max_pairs), epoch), epoch)


def clopper_pearson(counts: npt.NDArray[np.int64], n: npt.NDArray[np.int64], alpha: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Exact binomial bounds: Pr[P < lower] ≤ alpha and Pr[P > upper] ≤ alpha, elementwise.

    ``lower = Beta⁻¹(alpha; c, n − c + 1)`` (0 when c = 0), ``upper = Beta⁻¹(1 − alpha; c + 1, n − c)``
    (1 when c = n).
    """
    c = np.asarray(counts, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    lower = np.zeros_like(c)
    upper = np.ones_like(c)
    lo = c > 0
    hi = c < n
    # the Beta quantiles from scipy.special (scipy.stats.beta.ppf / .isf give the same numbers, at
    # an import of several tenths of a second)
    lower[lo] = betaincinv(c[lo], n[lo] - c[lo] + 1.0, alpha[lo])
    upper[hi] = betainccinv(c[hi] + 1.0, n[hi] - c[hi], alpha[hi])
    return lower, upper


@dataclass(frozen=True)
class ConfidenceSets:
    """C(s, a) for every pair of M̃, flattened (pair index s·|A| + a).

    Attributes:
        ptr: pair i's cells are ``cells[ptr[i]:ptr[i+1]]``, by increasing successor.
        cells: successor state ids of the cells (observed successors, and composed ones: ``observed``).
        lower / upper: the bounds of each cell (Clopper-Pearson; products of them for factored sets).
        rest_lower / rest_upper: the bounds of each pair's rest cell (every other successor).
        heldout: held-out draws per pair.
        alpha: per pair, the failure probability of each side of each of its cells.
        freq / rest_freq: the held-out frequencies of the observed cells and of the rest cell.
        radius: per pair, the L1 radius r of the second set, {q : ‖q − p̂‖₁ ≤ r}.
        p: the failure probability of (★).
        max_pairs: the label budget of the split (None: the epoch split alone).
        method: how the sets were built (``METHOD``, or ``factored.FACTORED_METHOD``).
        heldout_total: the draws that counted cell masses, when that is not Σ ``heldout`` (factored
            sets pool draws across pairs).
        observed: per cell, whether the pair showed that successor (None: every cell): factored
            sets also have *composed* cells, successors whose every part is a cell of its factor.
    """

    ptr: npt.NDArray[np.int64]
    cells: npt.NDArray[np.int64]
    lower: npt.NDArray[np.float64]
    upper: npt.NDArray[np.float64]
    rest_lower: npt.NDArray[np.float64]
    rest_upper: npt.NDArray[np.float64]
    heldout: npt.NDArray[np.int64]
    p: float
    max_pairs: int | None
    alpha: npt.NDArray[np.float64] | None = None
    freq: npt.NDArray[np.float64] | None = None
    rest_freq: npt.NDArray[np.float64] | None = None
    radius: npt.NDArray[np.float64] | None = None
    method: str = METHOD
    heldout_total: int | None = None
    observed: npt.NDArray[np.bool_] | None = None
    _cell_keys: tuple[int, npt.NDArray[np.int64], npt.NDArray[np.int64]] | None = field(default=None, repr=False, compare=False)

    @property
    def num_pairs(self) -> int:
        return len(self.ptr) - 1

    def widths(self) -> npt.NDArray[np.float64]:
        """Per pair, Σ over its cells (rest included) of u − l: how loose C(s, a) is."""
        w = np.add.reduceat(self.upper - self.lower, self.ptr[:-1]) if len(self.cells) else np.zeros(self.num_pairs)
        empty = self.ptr[1:] == self.ptr[:-1]
        w = np.where(empty, 0.0, w)
        return w + (self.rest_upper - self.rest_lower)

    def cells_of(self, pairs: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Every observed cell of the pairs, pair after pair: (position in ``pairs``, cell index into
        ``cells``/``lower``/``upper``/``freq``)."""
        lens = np.diff(self.ptr)[pairs]
        return np.repeat(np.arange(len(pairs), dtype=np.int64), lens), ranges(self.ptr[pairs], lens)

    def cell_index(self, pairs: npt.NDArray[np.int64], successors: npt.NDArray[np.int64], num_states: int) -> npt.NDArray[np.int64]:
        """The index of the cell ``successors[i]`` of pair ``pairs[i]``, or −1 where it is none (the
        successor is in the pair's rest cell); ``num_states`` bounds the successor ids."""
        if self._cell_keys is None or self._cell_keys[0] != num_states:
            key = np.repeat(np.arange(self.num_pairs, dtype=np.int64), np.diff(self.ptr)) * num_states + self.cells
            order = np.argsort(key, kind="stable")
            object.__setattr__(self, "_cell_keys", (num_states, key[order], order))
        _, keys, order = self._cell_keys  # type: ignore[misc]
        want = np.asarray(pairs, dtype=np.int64) * num_states + successors
        if len(keys) == 0:
            return np.full(len(want), -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        return np.where(keys[pos] == want, order[pos], -1)


def confidence_sets(model: EmpiricalGame, p: float, *, max_pairs: int | None = None) -> ConfidenceSets:
    """The sets C(s, a) of every pair of M̃ at failure probability ``p`` (module docstring).

    Args:
        model: an estimate that kept held-out draws (``bfs_estimate(..., split=…)``).
        p: failure probability of (★), 0 < p < 1.
        max_pairs: an a-priori bound on the pairs the estimation could ever label (its state
            budget times |A|), or None.

    Raises:
        CertificateUnavailable: the estimate has no held-out draws, or a pair's total is not one
            of its declared levels.
    """
    if model.heldout_next is None or model.heldout_counts is None:
        raise CertificateUnavailable(
            "this estimate kept no held-out draws (bfs_estimate(..., split=0)), so no confidence set is valid; "
            "estimate with split > 0"
        )
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p}")
    levels = tuple(model.levels) or (model.samples_per_pair,)
    num_a = model.num_joint_actions
    ptr = [0]
    cells: list[npt.NDArray[np.int64]] = []
    cell_counts: list[npt.NDArray[np.int64]] = []
    rest, held, labels = [], [], []
    for s in range(model.num_states):
        for a in range(num_a):
            nxt, cnt = model.next_states[s][a], model.counts[s][a]
            hn, hc = model.heldout_next[s][a], model.heldout_counts[s][a]
            total = int(cnt.sum())
            if total not in levels:
                raise CertificateUnavailable(f"pair ({s}, {a}) has {total} samples, not one of the declared levels {levels}")
            held_full = np.zeros(len(nxt), dtype=np.int64)
            if len(hn):
                held_full[np.searchsorted(nxt, hn)] = hc
            prior = cnt - held_full
            keep = prior > 0
            cells.append(nxt[keep])
            cell_counts.append(held_full[keep])
            rest.append(int(held_full[~keep].sum()))
            held.append(int(hc.sum()))
            labels.append(s * num_a + a + 1)
            ptr.append(ptr[-1] + int(keep.sum()))
    ptr_a = np.asarray(ptr, dtype=np.int64)
    n_cells = np.diff(ptr_a) + 1  # observed cells + the rest cell
    heldout = np.asarray(held, dtype=np.int64)
    delta_pair = label_failure(np.asarray(labels, dtype=np.int64), p, max_pairs) / len(levels)
    alpha_pair = delta_pair / 2.0 / (2.0 * n_cells)  # half of δ to the boxes: per cell and side
    cells_a = np.concatenate(cells) if cells else np.zeros(0, dtype=np.int64)
    counts_a = np.concatenate(cell_counts) if cell_counts else np.zeros(0, dtype=np.int64)
    pair_of_cell = np.repeat(np.arange(len(heldout)), np.diff(ptr_a))
    lower, upper = clopper_pearson(counts_a, heldout[pair_of_cell], alpha_pair[pair_of_cell])
    rest_counts = np.asarray(rest, dtype=np.int64)
    rest_lower, rest_upper = clopper_pearson(rest_counts, heldout, alpha_pair)
    n_safe = np.maximum(heldout, 1)
    return ConfidenceSets(
        ptr_a, cells_a, lower, upper, rest_lower, rest_upper, heldout, float(p), max_pairs, alpha_pair,
        freq=counts_a / n_safe[pair_of_cell], rest_freq=rest_counts / n_safe,
        radius=weissman_radius(n_cells, heldout, delta_pair / 2.0),  # the other half to the L1 balls
    )


def weissman_radius(cells: npt.NDArray[np.int64], n: npt.NDArray[np.int64], delta: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """r with Pr[‖p̂ − P‖₁ ≥ r] ≤ δ for n draws on ``cells`` outcomes (Weissman et al. 2003:
    the probability is at most (2^k − 2) e^{−n r² / 2}); inf when n = 0."""
    k = np.asarray(cells, dtype=np.float64)
    log_events = np.log(np.maximum(np.exp2(np.minimum(k, 60.0)) - 2.0, 1.0)) + np.maximum(k - 60.0, 0.0) * math.log(2.0)
    n_f = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.where(n_f > 0, np.sqrt(2.0 * (log_events - np.log(delta)) / np.maximum(n_f, 1.0)), np.inf)


def projected_sets(sets: ConfidenceSets, model: EmpiricalGame, totals: dict[int, int]) -> ConfidenceSets:
    """The sets as they would be if pair f had ``totals[f]`` draws with the same frequencies:
    a forecast for choosing where to sample (never a bound: nothing was drawn).

    The cells stay as they are; the new draws would be held out (the current ones fixing cells),
    with counts n_new · P̃(cell | observed cells) and none in the rest cell: after a refinement the
    cells are the successors of all earlier draws, so what the rest cell holds now would mostly
    become cells (an optimistic forecast, as a test of whether a budget could suffice should be).
    """
    assert sets.alpha is not None
    lower, upper = sets.lower.copy(), sets.upper.copy()
    rest_lower, rest_upper = sets.rest_lower.copy(), sets.rest_upper.copy()
    heldout = sets.heldout.copy()
    freq = None if sets.freq is None else sets.freq.copy()
    rest_freq = None if sets.rest_freq is None else sets.rest_freq.copy()
    radius = None if sets.radius is None else sets.radius.copy()
    num_a = model.num_joint_actions
    for f, total in totals.items():
        s, a = divmod(f, num_a)
        nxt, cnt = model.next_states[s][a], model.counts[s][a]
        n_now = int(cnt.sum())
        n_new = int(total) - n_now
        if n_new <= 0:
            continue
        lo, hi = int(sets.ptr[f]), int(sets.ptr[f + 1])
        pos = np.searchsorted(nxt, sets.cells[lo:hi])
        share = cnt[pos] / max(int(cnt[pos].sum()), 1)
        c = np.round(share * n_new).astype(np.int64)
        rest = 0
        alpha = np.full(hi - lo, sets.alpha[f])
        lower[lo:hi], upper[lo:hi] = clopper_pearson(c, np.full(hi - lo, n_new), alpha)
        rl, ru = clopper_pearson(np.array([rest]), np.array([n_new]), np.array([sets.alpha[f]]))
        rest_lower[f], rest_upper[f] = rl[0], ru[0]
        heldout[f] = n_new
        if freq is not None and radius is not None and rest_freq is not None:
            freq[lo:hi], rest_freq[f] = c / n_new, rest / n_new
            # the L1 radius scales as 1/sqrt(n) at a fixed level
            radius[f] = sets.radius[f] * math.sqrt(max(int(sets.heldout[f]), 1) / n_new) if sets.radius is not None else np.inf
    return ConfidenceSets(sets.ptr, sets.cells, lower, upper, rest_lower, rest_upper, heldout, sets.p, sets.max_pairs, sets.alpha,
                          freq=freq, rest_freq=rest_freq, radius=radius, method=sets.method)


def samples_needed(width: float, p_cell: float) -> int:
    """Held-out draws a nearly deterministic cell needs for its rest bound to fall to ``width``:
    the n with 1 − (p_cell)^(1/n) ≤ width (Clopper-Pearson upper bound at zero count)."""
    return int(math.ceil(math.log(p_cell) / math.log1p(-width)))
