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

**Windows.** For k = 0, 1, … the window g_k = ⌊2^(3 + k/4)⌋ (four per doubling: 8, 9, 11, 13, 16,
…): the stream's first ⌊g_k / 16⌋ draws fix the factor's *cells* (the parts they showed, and a rest
cell for every other part) and draws ⌊g_k / 16⌋ … g_k − 1 count them: a fixed window of the i.i.d.
sequence, so the exact Clopper-Pearson interval of each cell holds with its level whatever was
decided from any other draw (as for a joint pair's held-out draws in ``confidence``). A stream of N
draws uses its largest window g_k ≤ N, and counts at least (15/16) · 2^(−1/4) ≈ 79 % of its draws
(with windows of 2^m and a quarter fixing the cells it was 3/8 to 3/4: on seeds 0-4, Single Lane φ4
then needed 1.10M samples on average, now 0.70M, and Intersection φ1 0.54M, now 0.42M); a stream
with fewer than 8 draws has no cells (its rest cell is [0, 1]).

**Failure split.** Factor streams get labels k = 1, 2, … in the order of their first draw, and label
k may fail with δ_k = p / (2^j (j+1) (j+2)), j = ⌊log₂ k⌋ (Σ_k δ_k ≤ p, ``label_failure``); window k'
gets δ_k / ((k'+1)(k'+2)) (Σ_k' ≤ δ_k), split over the window's cells, the rest included, and the
two sides. So every interval of every window of every stream holds at once with probability ≥ 1 − p.

**Joint sets.** On that event, for a joint pair with factor cells C_i and bounds [l, u], a product
c = (c_1, …, c_n) of cells (c_i ∈ C_i) is one joint successor with probability Π_i P_i(c_i) ∈
[Π_i l_i, Π_i u_i] (independent factors multiply). Such a product is a joint cell when it is known:

- *observed*: the pair showed that successor;
- *composed*: the pair never showed it, but some state of M̃ has exactly those parts (distinct
  states have distinct parts, so that state is the successor). A rare outcome of one agent next to
  a rare outcome of another is seldom drawn together, yet each factor knows its own well: without
  these cells the product's mass would sit in the rest cell, which a deviator's bound values at 1.

Everything else (successors with a part in some rest cell, and products of cells that are no state
of M̃) is the joint rest cell, with mass at most
  min( 1, Σ_i u_i(rest) + Π_i Σ_{c ∈ C_i} u_i(c) − Σ_{joint cells} Π_i u_i, 1 − Σ_{joint cells} Π_i l_i ),
since Π_i Σ_{c ∈ C_i} u_i(c) is Σ over all products of Π_i u_i. The true P(s, a, ·) lies in that box,
so the robust DP's L_j and U_j hold as in ``confidence``. A composed cell is no successor in π's
support graph, so the support-graph builder (``support_problem``) moves it into the rest cell of
π's own rows (its bounds added to the rest's) and keeps it in deviation rows, whose ⊤ nodes any
state of M̃ can reach; the policy such a certificate is of punishes on those nodes too
(``search.verify.nash_policy_of`` with the sets).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..arrays import ranges
from ..markov.empirical import EmpiricalGame
from ..markov.protocols import FactoredTransitions
from ..types import EnvState, JointActionTuple
from .confidence import ConfidenceSets, clopper_pearson, label_failure

__all__ = ["FACTORED_METHOD", "FactorSet", "FactorStreams", "PairIndex", "factor_sets", "factored_confidence_sets",
           "DrawLog", "window_index", "window_size"]

FACTORED_METHOD = (
    "per agent, the draws of every joint pair sharing a factor key pooled in the order drawn; cells fixed by a "
    "stream's first sixteenth of a window of 2^(3 + k/4) draws, masses from the rest of it; Clopper-Pearson boxes "
    "multiplied into the joint pairs'; union bound over streams, windows, cells and sides"
)
"""The confidence method of factored sets, as reported in certificates."""

DrawLog = Sequence[tuple[EnvState, JointActionTuple, dict[EnvState, int]]]
"""The estimation draws in the order drawn (``Sampler.log_draws``)."""

_Batches = list[tuple[int, Counter[Hashable]]]
"""One stream's batches: (the batch's position in the log, what the stream's draws in it showed)."""

_FIRST_WINDOW = 3
"""The smallest window exponent m: g_m = 8 draws."""

_PER_DOUBLING = 4
"""Windows per doubling of their size (module docstring, Windows)."""

_FIX_SHARE = 16
"""A window's first 1 / _FIX_SHARE draws fix its cells (module docstring, Windows)."""


@dataclass(frozen=True)
class FactorSet:
    """The set of one factor stream: per cell (a part) its bounds and held-out frequency, and the
    rest cell's upper bound; ``heldout`` draws counted, ``alpha`` per cell and side."""

    cells: dict[Hashable, tuple[float, float, float]]
    rest_upper: float
    heldout: int
    alpha: float


class FactorStreams:
    """The factor streams of a growing draw log (``update`` reads the entries added since the last
    call), and the set of each stream, recomputed only when the stream has grown."""

    def __init__(self, game: FactoredTransitions) -> None:
        self.game = game
        self.streams: dict[tuple[int, Hashable], list[tuple[int, Counter[Hashable]]]] = {}
        self.read = 0
        self._parts: dict[EnvState, tuple[Hashable, ...]] = {}
        self._cache: dict[tuple[int, Hashable], tuple[int, FactorSet]] = {}
        self._prefixes: dict[tuple[int, Hashable], dict[int, Counter[Hashable]]] = {}
        self._full: dict[tuple[int, Hashable], Counter[Hashable]] = {}  # what each stream's real draws showed
        self._keys: dict[tuple[EnvState, JointActionTuple], tuple[Hashable, ...]] = {}
        self._walks: dict[tuple[int, Hashable], tuple[_Walk, _Walk]] = {}  # for windows' starts, for their ends
        self.pair_index = PairIndex()  # the ids of M̃'s pairs' factor keys and states' parts
        self._label: dict[tuple[int, Hashable], int] = {}
        self._seed = 0
        self._params: tuple[float, int] | None = None

    def keys_of(self, state: EnvState, joint: JointActionTuple) -> tuple[Hashable, ...]:
        """``game.factor_keys(state, joint)``, read once per pair."""
        found = self._keys.get((state, joint))
        if found is None:
            found = self._keys[(state, joint)] = tuple(self.game.factor_keys(state, joint))
        return found

    def update(self, log: DrawLog) -> None:
        """Append the batches of ``log[self.read:]`` to their streams."""
        for b in range(self.read, len(log)):
            for fk, shown in self._append(self.streams, b, log[b]):
                full = self._full.get(fk)
                if full is None:
                    full = self._full[fk] = Counter()
                full.update(shown)
        self.read = len(log)

    def _append(self, streams: dict[tuple[int, Hashable], list[tuple[int, Counter[Hashable]]]], b: int,
                entry: tuple[EnvState, JointActionTuple, dict[EnvState, int]],
                ) -> list[tuple[tuple[int, Hashable], Counter[Hashable]]]:
        """Add what batch ``b`` showed to each agent's stream; returns (stream, what it showed) per agent."""
        state, joint, counts = entry
        keys = self.keys_of(state, tuple(joint))
        per_agent: list[Counter[Hashable]] = [Counter() for _ in keys]
        for succ, c in counts.items():
            parts = self._parts.get(succ)
            if parts is None:
                parts = self._parts[succ] = tuple(self.game.state_parts(succ))
            for i, part in enumerate(parts):
                per_agent[i][part] += c
        out = []
        for i, key in enumerate(keys):
            streams.setdefault((i, key), []).append((b, per_agent[i]))
            out.append(((i, key), per_agent[i]))
        return out

    def _real_draws(self, fk: tuple[int, Hashable]) -> int:
        """The draws stream ``fk`` holds (real ones, not a forecast's)."""
        full = self._full.get(fk)
        return sum(full.values()) if full is not None else 0

    def _memo(self, fk: tuple[int, Hashable]) -> Callable[[int, _Batches], Counter[Hashable]]:
        """The prefixes of stream ``fk``, each walk resumed where the last one over real draws
        stopped: what its first n draws showed cannot change once the stream holds n real draws
        (batches are only appended), forecasts or not. A forecast's prefix longer than the real
        draws starts from all of them (every real batch lies inside it) and walks the forecast's
        batches only."""
        known = self._prefixes.setdefault(fk, {})
        real = self._real_draws(fk)
        walks = self._walks.get(fk)
        if walks is None:
            walks = self._walks[fk] = (_Walk(), _Walk())
        batches = self.streams.get(fk, [])

        def prefix(length: int, grown: _Batches) -> Counter[Hashable]:
            if length > real:
                return _Walk(len(batches), real, self._full.get(fk, Counter())).prefix(
                    grown, length, self._label[fk], self._seed)
            if length not in known:  # a window's start (g/16) and end (g): each grows with the windows
                walk = walks[0] if length < walks[1].taken else walks[1]
                known[length] = walk.prefix(batches, length, self._label[fk], self._seed)
            return known[length]

        return prefix

    def sets(self, p: float, *, seed: int, extra: DrawLog = ()) -> dict[tuple[int, Hashable], FactorSet]:
        """The set of every stream; ``extra`` batches are appended to a copy (a forecast)."""
        streams = self.streams
        forecast: dict[tuple[int, Hashable], int] = {}  # the forecast's draws per stream
        if extra:
            streams = dict(streams)
            grown: dict[tuple[int, Hashable], list[tuple[int, Counter[Hashable]]]] = {}
            for k, entry in enumerate(extra):
                self._append(grown, self.read + k, entry)
            for fk, batches in grown.items():
                streams[fk] = [*streams.get(fk, []), *batches]
                forecast[fk] = sum(sum(c.values()) for _, c in batches)
        if (p, seed) != self._params:  # every set depends on p, and a cut batch's order on the seed
            self._params, self._seed, self._walks, self._prefixes, self._cache = (p, seed), seed, {}, {}, {}
        out = {}
        for label, (fk, batches) in enumerate(streams.items()):
            self._label.setdefault(fk, label + 1)
            cached = self._cache.get(fk)
            if cached is not None and cached[0] == len(batches):
                out[fk] = cached[1]
                continue
            total = self._real_draws(fk) + forecast.get(fk, 0)
            out[fk] = _factor_set(batches, label + 1, p, seed, self._memo(fk), total=total)
            if streams is self.streams:
                self._cache[fk] = (len(batches), out[fk])
        return out


class _Walk:
    """A resumable walk along one stream's real batches: the counts of the batches before batch
    ``index`` (``before``, ``taken`` draws), from which any longer prefix continues."""

    def __init__(self, index: int = 0, taken: int = 0, before: Counter[Hashable] | None = None) -> None:
        self.index, self.taken = index, taken
        self.before = Counter(before) if before is not None else Counter[Hashable]()

    def prefix(self, batches: list[tuple[int, Counter[Hashable]]], length: int, label: int, seed: int) -> Counter[Hashable]:
        """What the first ``length`` draws showed (the same as ``_prefix``); the walk moves on to the
        batch the boundary cuts, for lengths asked in increasing order (others start over)."""
        if length < self.taken:
            self.index, self.taken, self.before = 0, 0, Counter()
        while self.index < len(batches):
            size = sum(batches[self.index][1].values())
            if self.taken + size > length:
                break
            self.before.update(batches[self.index][1])
            self.taken += size
            self.index += 1
        out = Counter(self.before)
        if self.taken < length and self.index < len(batches):
            b, counts = batches[self.index]
            out.update(_cut(counts, length - self.taken, label, seed, b))
        return out


def factor_sets(log: DrawLog, game: FactoredTransitions, p: float, *, seed: int) -> dict[tuple[int, Hashable], FactorSet]:
    """The set of every factor stream (i, key) the draws in ``log`` feed (module docstring)."""
    streams = FactorStreams(game)
    streams.update(log)
    return streams.sets(p, seed=seed)


def window_size(k: int) -> int:
    """g_k, the draws of window k = 0, 1, …: ⌊2^(3 + k/4)⌋ (module docstring, Windows)."""
    return int(math.floor(2.0 ** (_FIRST_WINDOW + k / _PER_DOUBLING) + 1e-9))


def window_index(total: int) -> int:
    """The largest k with g_k ≤ ``total`` (−1 when even g_0 is larger)."""
    if total < window_size(0):
        return -1
    k = int(math.floor(_PER_DOUBLING * (math.log2(total) - _FIRST_WINDOW) + 1e-9))
    while window_size(k + 1) <= total:
        k += 1
    while window_size(k) > total:
        k -= 1
    return k


def _factor_set(
    batches: list[tuple[int, Counter[Hashable]]], label: int, p: float, seed: int,
    memo: Callable[[int, _Batches], Counter[Hashable]] | None = None, *,
    total: int | None = None,
) -> FactorSet:
    """The set of one stream from its batches (``total``: their draws, when the caller knows them)."""
    if total is None:
        total = sum(sum(c.values()) for _, c in batches)
    k = window_index(total)
    if k < 0:
        return FactorSet({}, 1.0, 0, 0.0)
    end = window_size(k)
    start = end // _FIX_SHARE
    memo = memo or (lambda length, grown: _prefix(grown, length, label, seed))
    fixed = memo(start, batches)
    upto = memo(end, batches)
    cells = sorted(fixed, key=repr)
    held = {c: upto[c] - fixed.get(c, 0) for c in upto}
    n = end - start
    delta = float(label_failure(np.asarray([label]), p, None)[0]) / ((k + 1) * (k + 2))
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
    call sees the same order (a walk from the start, ``_Walk``)."""
    return _Walk().prefix(batches, length, label, seed)


def _cut(counts: Counter[Hashable], first: int, label: int, seed: int, b: int) -> dict[Hashable, int]:
    """What the first ``first`` draws of batch ``b`` showed, in its order drawn from (seed, label, b)."""
    keys = sorted(counts, key=repr)
    order = np.random.default_rng([seed, label, b]).permutation(np.repeat(np.arange(len(keys)), [counts[k] for k in keys]))
    shown = np.bincount(order[:first], minlength=len(keys))
    return {k: int(c) for k, c in zip(keys, shown) if c}


def factored_confidence_sets(
    model: EmpiricalGame, log: DrawLog | FactorStreams, game: FactoredTransitions, p: float, *, seed: int,
    extra: DrawLog = (), layout: ConfidenceSets | None = None,
) -> ConfidenceSets:
    """C(s, a) for every pair of M̃ from the pooled factor streams of ``log`` (module docstring).

    Args:
        model: M̃ (its pairs, observed successors and states index the sets).
        log: every estimation draw behind ``model``, in the order drawn (or its streams, kept up to date).
        game: the game's factorization.
        p: failure probability of all the sets together, 0 < p < 1.
        seed: the run's seed for the order inside a batch a window boundary cuts.
        extra: batches appended for a forecast (never a bound).
        layout: sets of the same ``model`` whose cells these sets keep, cell for cell (a forecast
            read through a robust problem built on ``layout``); None: the cells of the module
            docstring, observed and composed.
    """
    if not isinstance(log, FactorStreams):  # a plain log: its streams read once
        streams = FactorStreams(game)
        streams.update(log)
        log = streams
    factors = log.sets(p, seed=seed, extra=extra)
    pair_factor, index, state_part, part_ids = log.pair_index.tables(model, log.keys_of, game, factors)
    tables = [_factor_table(i, index[i], part_ids[i], factors) for i in range(pair_factor.shape[1])]
    if layout is not None:
        src = np.repeat(np.arange(layout.num_pairs, dtype=np.int64), np.diff(layout.ptr))
        succ, observed = layout.cells, layout.observed
    else:
        src, succ, _ = model.successors(np.arange(model.num_states * model.num_joint_actions, dtype=np.int64))
        observed = None
    lo, hi, fr, inside = _joint_cells(tables, pair_factor[src], state_part[succ])
    products = _cell_products(tables, pair_factor)
    if layout is None:
        keep = np.flatnonzero(inside)
        src, succ, lo, hi, fr = src[keep], succ[keep], lo[keep], hi[keep], fr[keep]
        more = _composed_cells(tables, pair_factor, state_part, (src, succ, hi), products, model.num_states)
        if len(more[0]):
            src, succ, lo, hi, fr, observed = _merged((src, succ, lo, hi, fr), more)
    return _joint_sets(tables, pair_factor, products, src, succ, lo, hi, fr, observed, factors, p)


def _cell_products(
    tables: list[tuple[npt.NDArray[np.float64], ...]], pair_factor: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """Per pair, Π_i Σ_{c ∈ C_i} u_i(c): the upper bounds of all products of its factors' cells, summed."""
    products = np.ones(len(pair_factor))
    for i, table in enumerate(tables):
        products *= table[6][pair_factor[:, i]]  # Σ_cells u of each factor
    return products


def _joint_cells(
    tables: list[tuple[npt.NDArray[np.float64], ...]], factor_of: npt.NDArray[np.int64], parts: npt.NDArray[np.int64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Per joint successor (its pair's factor ids ``factor_of`` and its parts ``parts``, both
    successors × agents): [Π_i l_i, Π_i u_i], Π_i of the held-out frequencies, and whether every
    part is a cell of its factor (the bounds are then those of the module docstring; else 0, 0, 0)."""
    n = len(factor_of)
    lo, hi, fr = np.ones(n), np.ones(n), np.ones(n)
    inside = np.ones(n, dtype=bool)
    for i, (low, up, freq, *_) in enumerate(tables):
        g, part = factor_of[:, i], parts[:, i]
        inside &= np.isfinite(low[g, part])
        lo *= np.nan_to_num(low[g, part])
        hi *= np.nan_to_num(up[g, part])
        fr *= np.nan_to_num(freq[g, part])
    return lo, hi, fr, inside


_COMPOSED_PER_PAIR = 4096
"""A pair whose factors' cells combine into more joint successors than this keeps the ones it never
showed in its rest cell (sound, only looser)."""


def _composed_cells(
    tables: list[tuple[npt.NDArray[np.float64], ...]], pair_factor: npt.NDArray[np.int64],
    state_part: npt.NDArray[np.int64], shown: tuple[npt.NDArray[Any], ...], products: npt.NDArray[np.float64],
    num_states: int,
) -> tuple[npt.NDArray[Any], ...]:
    """The composed cells (module docstring): per pair, every product of its factors' cells that the
    pair never showed but whose parts are those of a state of M̃, as (pair, state, Π l, Π u, Π f).

    Distinct states have distinct parts (``FactoredTransitions.state_parts``), so such a product is
    exactly one successor, with probability Π_i P_i(c_i) ∈ [Π l_i, Π u_i]. Only pairs whose cells'
    products leave mass unexplained by their joint cells (``shown``: pair, successor, Π u) are looked at."""
    empty = tuple(np.zeros(0, dtype=t) for t in (np.int64, np.int64, float, float, float))
    radix = [max(int(t[0].shape[1]), 1) for t in tables]
    if not tables or math.prod(radix) >= 2**62:
        return empty
    src, succ, hi = shown
    n_pairs = len(pair_factor)
    combos = np.ones(n_pairs)
    for i, table in enumerate(tables):
        combos *= np.isfinite(table[0]).sum(axis=1)[pair_factor[:, i]]
    explained = np.bincount(src, weights=hi, minlength=n_pairs)
    shown = np.bincount(src, minlength=n_pairs)
    pairs = np.flatnonzero((products - explained > 1e-12) & (combos > shown) & (combos <= _COMPOSED_PER_PAIR))
    if len(pairs) == 0:
        return empty
    code = np.zeros(len(pairs), dtype=np.int64)
    lo, up, fr = np.ones(len(pairs)), np.ones(len(pairs)), np.ones(len(pairs))
    scale = 1
    for i, (low, upper, freq, *_) in enumerate(tables):
        g_cell, part = np.nonzero(np.isfinite(low))  # the factors' cells, factor by factor
        ptr = np.searchsorted(g_cell, np.arange(low.shape[0] + 1))
        g = pair_factor[pairs, i]
        lens = ptr[g + 1] - ptr[g]
        at = ranges(ptr[g], lens)
        rep = np.repeat(np.arange(len(pairs)), lens)
        pairs, code = pairs[rep], code[rep] + part[at] * scale
        g_at, p_at = g_cell[at], part[at]
        lo, up, fr = lo[rep] * low[g_at, p_at], up[rep] * upper[g_at, p_at], fr[rep] * freq[g_at, p_at]
        scale *= radix[i]
    state_code = (state_part * np.cumprod([1, *radix[:-1]], dtype=np.int64)[None, :]).sum(axis=1)
    order = np.argsort(state_code, kind="stable")
    pos = np.minimum(np.searchsorted(state_code[order], code), max(len(order) - 1, 0))
    hit = state_code[order][pos] == code
    state = order[pos]
    seen = np.isin(pairs * num_states + state, src * num_states + succ)
    pick = np.flatnonzero(hit & ~seen)
    return pairs[pick], state[pick], lo[pick], up[pick], fr[pick]


def _merged(
    shown: tuple[npt.NDArray[Any], ...], composed: tuple[npt.NDArray[Any], ...],
) -> tuple[npt.NDArray[Any], ...]:
    """The observed cells and the composed ones in one list, pair by pair and by state within a pair,
    with the flag ``observed``."""
    src = np.concatenate([shown[0], composed[0]])
    succ = np.concatenate([shown[1], composed[1]])
    order = np.lexsort((succ, src))
    observed = np.concatenate([np.ones(len(shown[0]), dtype=bool), np.zeros(len(composed[0]), dtype=bool)])
    rest = (np.concatenate([a, b])[order] for a, b in zip(shown[2:], composed[2:]))
    return (src[order], succ[order], *rest, observed[order])


def _joint_sets(
    tables: list[tuple[npt.NDArray[np.float64], ...]], pair_factor: npt.NDArray[np.int64],
    products: npt.NDArray[np.float64], src: npt.NDArray[np.int64], succ: npt.NDArray[np.int64], lo: npt.NDArray[np.float64],
    hi: npt.NDArray[np.float64], fr: npt.NDArray[np.float64], observed: npt.NDArray[np.bool_] | None,
    factors: dict[tuple[int, Hashable], FactorSet], p: float,
) -> ConfidenceSets:
    """The ``ConfidenceSets`` of the joint cells (pair ``src``, successor ``succ``, sorted by pair)
    and of each pair's rest cell (module docstring, Joint sets); ``products``: ``_cell_products``."""
    n_pairs = len(pair_factor)
    rest_hi = np.zeros(n_pairs)
    heldout = np.full(n_pairs, np.iinfo(np.int64).max, dtype=np.int64)
    alpha = np.ones(n_pairs)
    for i, (_, _, _, rest, held, alph, _) in enumerate(tables):
        gp = pair_factor[:, i]
        rest_hi += rest[gp]
        heldout = np.minimum(heldout, held[gp])
        alpha = np.minimum(alpha, alph[gp])
    cells_per = np.bincount(src, minlength=n_pairs)
    sum_lo = np.bincount(src, weights=lo, minlength=n_pairs)
    sum_hi = np.bincount(src, weights=hi, minlength=n_pairs)
    sum_fr = np.bincount(src, weights=fr, minlength=n_pairs)
    ptr = np.zeros(n_pairs + 1, dtype=np.int64)
    ptr[1:] = np.cumsum(cells_per)
    rest_upper = np.minimum(np.minimum(1.0, rest_hi + np.maximum(0.0, products - sum_hi)), np.maximum(0.0, 1.0 - sum_lo))
    return ConfidenceSets(
        ptr, succ.astype(np.int64), lo, hi, np.zeros(n_pairs), rest_upper, np.maximum(heldout, 1),
        float(p), None, alpha, freq=fr, rest_freq=np.maximum(0.0, 1.0 - sum_fr), radius=np.full(n_pairs, np.inf),
        method=FACTORED_METHOD, heldout_total=int(sum(f.heldout for f in factors.values())), observed=observed,
    )


class PairIndex:
    """Per pair of M̃ and agent the id of its factor key, and per state of M̃ and agent the id of its
    part: kept from call to call and extended by the states a refined M̃ appended (ids are assigned
    at first sight and never change; a key without draws gets one too, and is vacuous). Rebuilt
    when M̃'s states are not an extension of the last ones."""

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self._states: list[EnvState] = []
        self._joints: list[JointActionTuple] = []
        self._pairs: list[npt.NDArray[np.int64]] = []
        self._parts: list[npt.NDArray[np.int64]] = []
        self.key_ids: list[dict[Hashable, int]] = []
        self.part_ids: list[dict[Hashable, int]] = []

    def tables(
        self, model: EmpiricalGame, keys_of: Callable[[EnvState, JointActionTuple], tuple[Hashable, ...]],
        game: FactoredTransitions, factors: dict[tuple[int, Hashable], FactorSet],
    ) -> tuple[npt.NDArray[np.int64], list[dict[Hashable, int]], npt.NDArray[np.int64], list[dict[Hashable, int]]]:
        """(pair → factor ids (pairs × agents), key ids per agent, state → part ids (states × agents), part
        ids per agent), every factor key of ``factors`` and every part of their cells with an id."""
        known = len(self._states)
        if (known > len(model.states) or list(model.joint_actions) != self._joints
                or model.states[:known] != self._states):
            self._reset()
            self._joints, known = list(model.joint_actions), 0
        new = model.states[known:]
        if new:
            if not self.key_ids:
                n_agents = len(keys_of(new[0], tuple(model.joint_actions[0]))) if model.joint_actions else 0
                self.key_ids = [{} for _ in range(n_agents)]
                self.part_ids = [{} for _ in range(n_agents)]
            ids, parts = self.key_ids, self.part_ids
            rows = [[ids[i].setdefault(k, len(ids[i])) for i, k in enumerate(keys_of(state, tuple(joint)))]
                    for state in new for joint in model.joint_actions]
            self._pairs.append(np.asarray(rows, dtype=np.int64).reshape(len(rows), len(ids)))
            shown = [[parts[i].setdefault(part, len(parts[i])) for i, part in enumerate(game.state_parts(x))]
                     for x in new]
            self._parts.append(np.asarray(shown, dtype=np.int64).reshape(len(new), len(parts)))
            self._states.extend(new)
        for i, key in factors:
            self.key_ids[i].setdefault(key, len(self.key_ids[i]))
        for fs in factors.values():  # parts that only factors know (never a state of M̃) get ids too
            for part in fs.cells:
                for ids in self.part_ids:
                    ids.setdefault(part, len(ids))
        width = len(self.key_ids)
        pair_factor = np.concatenate(self._pairs) if self._pairs else np.zeros((0, width), dtype=np.int64)
        state_part = np.concatenate(self._parts) if self._parts else np.zeros((0, width), dtype=np.int64)
        return pair_factor, self.key_ids, state_part, self.part_ids


def _factor_table(
    agent: int, index: dict[Hashable, int], part_ids: dict[Hashable, int], factors: dict[tuple[int, Hashable], FactorSet]
) -> tuple[npt.NDArray[np.float64], ...]:
    """One agent's factors as arrays: per (factor, part) the cell's lower, upper and frequency (NaN where
    the part is no cell), and per factor the rest cell's upper bound, held-out draws, α and Σ_cells u."""
    n_f, n_p = len(index), max(len(part_ids), 1)
    low, up, freq = (np.full((n_f, n_p), np.nan) for _ in range(3))
    rest, held, alpha, sum_up = np.ones(n_f), np.zeros(n_f), np.ones(n_f), np.zeros(n_f)
    for (i, key), fs in factors.items():
        if i != agent:
            continue
        g = index[key]
        rest[g], held[g], alpha[g] = fs.rest_upper, fs.heldout, fs.alpha if fs.alpha > 0 else 1.0
        for part, (lo, hi, f) in fs.cells.items():
            k = part_ids[part]
            low[g, k], up[g, k], freq[g, k] = lo, hi, f
        sum_up[g] = sum(v[1] for v in fs.cells.values())
    return low, up, freq, rest, held.astype(np.int64), alpha, sum_up
