"""Confidence sets for a game whose transition factors per agent, from pooled draws.

A game that declares ``FactoredTransitions`` says P(s' | s, a) = Π_i P_i(part_i(s') | key_i(s, a)).
Every draw of a joint pair (s, a) is then also a draw of P_i(· | key_i(s, a)) for each agent i,
and all the joint pairs that share a key feed one estimate: on Single Lane a car's (position,
action) is shared by 100 joint pairs, so its factor has a hundred times the draws of any joint
pair. The sets of the joint pairs are built from the factors' sets, and the robust DP
(``robust_dp``) uses them as it uses the per-pair sets of ``confidence``.

**One stream per factor.** The draws of factor (i, k) are ordered as they were drawn
(``Sampler.log_draws``: batch after batch; inside a batch in a uniformly random order, drawn from
a generator seeded by the run's seed and the batch's position only). Whatever the adaptive rounds
decide to sample next, the d-th draw of the stream is a fresh draw from P_i(· | k), independent of
the draws before it: the stream is a prefix of an i.i.d. sequence.

**Windows.** For g_m = 2^m (m ≥ 3) the stream's first g_m / 4 draws fix the factor's *cells* (the
parts they showed, and a rest cell for every other part) and draws g_m / 4 … g_m − 1 count them: a
fixed window of the i.i.d. sequence, so the exact Clopper-Pearson interval of each cell holds with
its level whatever was decided from any other draw (as for a joint pair's held-out draws in
``confidence``). A stream of N draws uses its largest window with g_m ≤ N (at least 3/8 of its
draws); a stream with fewer than 8 draws has no cells (its rest cell is [0, 1]).

**Failure split.** Factor streams get labels k = 1, 2, … in the order of their first draw, and label
k may fail with δ_k = p / (2^j (j+1) (j+2)), j = ⌊log₂ k⌋ (Σ_k δ_k ≤ p, ``label_failure``); window m
gets δ_k / ((m − 2)(m − 1)) (Σ_m ≤ δ_k), split over the window's cells, the rest included, and the
two sides. So every interval of every window of every stream holds at once with probability ≥ 1 − p.

**Joint sets.** On that event, for a joint pair with factor cells C_i and bounds [l, u]:

- an observed successor of the pair whose parts all lie in the factors' cells is a joint cell with
  [Π_i l_i, Π_i u_i] (independent factors multiply);
- everything else (successors with a part in some rest cell, and the products of cells the pair
  never showed) is the joint rest cell, with mass at most
  min( 1, Σ_i u_i(rest) + Π_i Σ_{c ∈ C_i} u_i(c) − Σ_{joint cells} Π_i u_i, 1 − Σ_{joint cells} Π_i l_i ).

The true P(s, a, ·) lies in that box, so the robust DP's L_j and U_j hold as in ``confidence``. Only
observed successors are cells, so the support-graph builder (``robust_join``) lists the same rows.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..markov.empirical import EmpiricalGame
from ..markov.protocols import FactoredTransitions
from ..types import EnvState, JointActionTuple
from .confidence import ConfidenceSets, clopper_pearson, label_failure

__all__ = ["FACTORED_METHOD", "FactorSet", "factor_sets", "factored_confidence_sets", "DrawLog"]

FACTORED_METHOD = (
    "per agent, the draws of every joint pair sharing a factor key pooled in the order drawn; cells fixed by a "
    "stream's first quarter of a window of 2^m draws, masses from the rest of it; Clopper-Pearson boxes multiplied "
    "into the joint pairs'; union bound over streams, windows, cells and sides"
)
"""The confidence method of factored sets, as reported in certificates."""

DrawLog = Sequence[tuple[EnvState, JointActionTuple, dict[EnvState, int]]]
"""The estimation draws in the order drawn (``Sampler.log_draws``)."""

_FIRST_WINDOW = 3
"""The smallest window exponent m: g_m = 8 draws."""


@dataclass(frozen=True)
class FactorSet:
    """The set of one factor stream: per cell (a part) its bounds and held-out frequency, and the
    rest cell's upper bound; ``heldout`` draws counted, ``alpha`` per cell and side."""

    cells: dict[Hashable, tuple[float, float, float]]
    rest_upper: float
    heldout: int
    alpha: float


def factor_sets(log: DrawLog, game: FactoredTransitions, p: float, *, seed: int) -> dict[tuple[int, Hashable], FactorSet]:
    """The set of every factor stream (i, key) the draws in ``log`` feed (module docstring)."""
    streams: dict[tuple[int, Hashable], list[tuple[int, Counter[Hashable]]]] = {}
    parts_of: dict[EnvState, tuple[Hashable, ...]] = {}
    for b, (state, joint, counts) in enumerate(log):
        keys = game.factor_keys(state, joint)
        per_agent: list[Counter[Hashable]] = [Counter() for _ in keys]
        for succ, c in counts.items():
            parts = parts_of.get(succ)
            if parts is None:
                parts = parts_of[succ] = tuple(game.state_parts(succ))
            for i, part in enumerate(parts):
                per_agent[i][part] += c
        for i, key in enumerate(keys):
            streams.setdefault((i, key), []).append((b, per_agent[i]))
    return {fk: _factor_set(batches, label + 1, p, seed) for label, (fk, batches) in enumerate(streams.items())}


def _factor_set(batches: list[tuple[int, Counter[Hashable]]], label: int, p: float, seed: int) -> FactorSet:
    total = sum(sum(c.values()) for _, c in batches)
    if total < 2**_FIRST_WINDOW:
        return FactorSet({}, 1.0, 0, 0.0)
    m = int(math.floor(math.log2(total)))
    end = 2**m
    start = end // 4
    fixed = _prefix(batches, start, label, seed)
    upto = _prefix(batches, end, label, seed)
    cells = sorted(fixed, key=repr)
    held = {c: upto[c] - fixed.get(c, 0) for c in upto}
    n = end - start
    delta = float(label_failure(np.asarray([label]), p, None)[0]) / ((m - _FIRST_WINDOW + 1) * (m - _FIRST_WINDOW + 2))
    alpha = delta / 2.0 / (len(cells) + 1)
    counts = np.asarray([held.get(c, 0) for c in cells], dtype=np.int64)
    rest = n - int(counts.sum())
    lo, hi = clopper_pearson(counts, np.full(len(cells), n, dtype=np.int64), np.full(len(cells), alpha))
    _, rest_hi = clopper_pearson(np.asarray([rest]), np.asarray([n]), np.asarray([alpha]))
    return FactorSet(
        {c: (float(lo[k]), float(hi[k]), float(counts[k]) / n) for k, c in enumerate(cells)}, float(rest_hi[0]), n, alpha,
    )


def _prefix(batches: list[tuple[int, Counter[Hashable]]], length: int, label: int, seed: int) -> Counter[Hashable]:
    """What the stream's first ``length`` draws showed; a batch the boundary cuts is put in a uniformly
    random order drawn from a generator seeded by (seed, label, the batch's position) alone, so every
    call sees the same order."""
    out: Counter[Hashable] = Counter()
    taken = 0
    for b, counts in batches:
        size = sum(counts.values())
        if taken + size <= length:
            out.update(counts)
            taken += size
            if taken == length:
                break
            continue
        keys = sorted(counts, key=repr)
        order = np.random.default_rng([seed, label, b]).permutation(np.repeat(np.arange(len(keys)), [counts[k] for k in keys]))
        first = np.bincount(order[: length - taken], minlength=len(keys))
        out.update({k: int(c) for k, c in zip(keys, first) if c})
        break
    return out


def factored_confidence_sets(
    model: EmpiricalGame, log: DrawLog, game: FactoredTransitions, p: float, *, seed: int
) -> ConfidenceSets:
    """C(s, a) for every pair of M̃ from the pooled factor streams of ``log`` (module docstring).

    Args:
        model: M̃ (its pairs and observed successors index the sets).
        log: every estimation draw behind ``model``, in the order drawn.
        game: the game's factorization.
        p: failure probability of all the sets together, 0 < p < 1.
        seed: the run's seed for the order inside a batch a window boundary cuts.
    """
    factors = factor_sets(log, game, p, seed=seed)
    parts = [tuple(game.state_parts(s)) for s in model.states]
    vacuous = FactorSet({}, 1.0, 0, 0.0)
    ptr, cells, lower, upper, freq = [0], [], [], [], []
    rest_upper, rest_freq, heldout, alpha = [], [], [], []
    for s, state in enumerate(model.states):
        for a, joint in enumerate(model.joint_actions):
            fs = [factors.get((i, k), vacuous) for i, k in enumerate(game.factor_keys(state, joint))]
            row = _joint_row(model.next_states[s][a], parts, fs)
            for x, lo, hi, f in row:
                cells.append(x)
                lower.append(lo)
                upper.append(hi)
                freq.append(f)
            ptr.append(len(cells))
            sum_lo, sum_hi = sum(r[1] for r in row), sum(r[2] for r in row)
            products = math.prod(sum(v[1] for v in f.cells.values()) for f in fs)
            rest_upper.append(min(1.0, sum(f.rest_upper for f in fs) + max(0.0, products - sum_hi), max(0.0, 1.0 - sum_lo)))
            rest_freq.append(max(0.0, 1.0 - sum(r[3] for r in row)))
            heldout.append(max(1, min(f.heldout for f in fs)))
            alpha.append(min(f.alpha for f in fs))
    n_pairs = len(ptr) - 1
    return ConfidenceSets(
        np.asarray(ptr, dtype=np.int64), np.asarray(cells, dtype=np.int64), np.asarray(lower, dtype=np.float64),
        np.asarray(upper, dtype=np.float64), np.zeros(n_pairs), np.asarray(rest_upper, dtype=np.float64),
        np.asarray(heldout, dtype=np.int64), float(p), None, np.asarray(alpha, dtype=np.float64),
        freq=np.asarray(freq, dtype=np.float64), rest_freq=np.asarray(rest_freq, dtype=np.float64),
        radius=np.full(n_pairs, np.inf), method=FACTORED_METHOD,
        heldout_total=int(sum(f.heldout for f in factors.values())),
    )


def _joint_row(
    successors: npt.NDArray[np.int64], parts: Sequence[tuple[Hashable, ...]], fs: Sequence[FactorSet]
) -> list[tuple[int, float, float, float]]:
    """The joint cells of one pair: its observed successors whose parts all lie in the factors' cells,
    with (id, Π l_i, Π u_i, Π frequency_i)."""
    row = []
    for x in successors.tolist():
        bounds = [f.cells.get(part) for f, part in zip(fs, parts[x])]
        if any(b is None for b in bounds):
            continue
        row.append((int(x), math.prod(b[0] for b in bounds), math.prod(b[1] for b in bounds),  # type: ignore[index]
                    math.prod(b[2] for b in bounds)))  # type: ignore[index]
    return row
