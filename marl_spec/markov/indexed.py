"""An integer-indexed simulator for any game with a true model (``transition_distribution``).

``IndexedTransitions`` gives states integer ids (in order of first sight, from 0) and draws one
next state per (state id, joint-action id) pair for a whole batch in one call, from the same
table ``transition_distribution`` defines: the ``IndexedSimulator`` capability of
``markov.protocols`` that the vectorized learners use. A tabular game exposes it by delegating
``state_index``, ``state_of`` and ``sample_indexed`` to one of these.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ..types import EnvState, JointActionTuple
from .protocols import TransitionModel

__all__ = ["IndexedTransitions", "indexed_transitions"]


GUIDE = 128
"""Buckets of the guide table of ``IndexedTransitions.sample_indexed`` (a power of two)."""

_BUCKETS = np.arange(GUIDE) / GUIDE


def _same(state: EnvState) -> EnvState:
    return state


class IndexedTransitions:
    """States as ids and batched sampling from a transition table.

    Args:
        transition_distribution: P(s, a, ·) as ``{next_state: prob}`` for a state and a joint-action tuple.
        joint_actions: the joint actions in id order (``itertools.product`` over the agents'
            action counts, the order of ``Sampler.joint_actions``).
        rng: returns the generator to draw with (read at every call, so a game may reseed it).
        canonical: the canonical spelling of a state (default: the state itself).
    """

    def __init__(
        self,
        transition_distribution: Callable[[EnvState, JointActionTuple], Mapping[EnvState, float]],
        joint_actions: Sequence[JointActionTuple],
        rng: Callable[[], np.random.Generator],
        canonical: Callable[[Any], EnvState] = _same,
    ) -> None:
        self._transition = transition_distribution
        self._joint = [tuple(a) for a in joint_actions]
        self._rng = rng
        self._canonical = canonical
        self._ids: dict[Any, int] = {}
        self._states: list[EnvState] = []
        self._next = np.zeros((0, 1), dtype=np.int32)
        self._cum = np.ones((0, 1), dtype=np.float64)  # row s·|A| + a, column k → P(outcomes 0 … k)
        self._guide = np.full((0, GUIDE), -1, dtype=np.int8)  # (row, bucket j) → first k with cum_k > j/G; −1: not built

    def state_index(self, state: Any) -> int:
        """The id of ``state`` (ids are assigned in order of first sight, from 0)."""
        sid = self._ids.get(state)
        if sid is None:
            s = self._canonical(state)
            sid = self._ids.get(s)
            if sid is None:
                sid = self._ids[s] = len(self._states)
                self._states.append(s)
            self._ids[state] = sid
        return sid

    def state_of(self, index: int) -> EnvState:
        """The state with id ``index`` (the inverse of ``state_index``)."""
        return self._states[int(index)]

    def _table(self, state: EnvState, joint_action: JointActionTuple) -> tuple[list[EnvState], list[float]]:
        dist = self._transition(state, joint_action)
        outcomes = list(dist)
        cumulative = np.cumsum([dist[o] for o in outcomes])
        return outcomes, list(cumulative / cumulative[-1])

    def _build_rows(self, rows: npt.NDArray[np.int64]) -> None:
        n_joint = len(self._joint)
        need = int(rows.max()) + 1
        if need > len(self._guide):
            grow = max(need, 2 * len(self._guide), 64 * n_joint) - len(self._guide)
            width = self._next.shape[1]
            self._next = np.concatenate([self._next, np.zeros((grow, width), dtype=self._next.dtype)])
            self._cum = np.concatenate([self._cum, np.ones((grow, width))])
            self._guide = np.concatenate([self._guide, np.full((grow, GUIDE), -1, dtype=self._guide.dtype)])
        for row in np.unique(rows[self._guide[rows, 0] < 0]).tolist():
            sid, aid = divmod(row, n_joint)
            outcomes, cumulative = self._table(self._states[sid], self._joint[aid])
            width = self._next.shape[1]
            if len(outcomes) > width:
                extra = len(outcomes) - width
                self._next = np.concatenate([self._next, np.repeat(self._next[:, -1:], extra, axis=1)], axis=1)
                self._cum = np.concatenate([self._cum, np.ones((len(self._cum), extra))], axis=1)
                width = len(outcomes)
                if width > np.iinfo(self._guide.dtype).max:
                    self._guide = self._guide.astype(np.int64)
            ids = [self.state_index(o) for o in outcomes]
            if len(self._states) > np.iinfo(self._next.dtype).max:
                self._next = self._next.astype(np.int64)
            self._next[row, : len(ids)] = ids
            self._next[row, len(ids) :] = ids[-1]
            self._cum[row, : len(ids)] = cumulative
            self._cum[row, len(ids) - 1 :] = 1.0
            self._guide[row] = np.searchsorted(self._cum[row, : len(ids)], _BUCKETS, side="right")

    def sample_indexed(
        self, states: npt.NDArray[np.int64], joint_actions: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.int64]:
        """One next-state id per (state id, joint-action id) pair, all drawn at once with one
        ``rng().random(n)`` (the caller counts ``n`` simulator steps).

        Outcome k of a row is drawn when u falls in [cum_{k−1}, cum_k): the first k whose
        cumulative probability exceeds u (the last one is 1 > u). The search for it starts at
        the row's guide entry for the bucket of u (the first k with cum_k > ⌊u·G⌋/G, exact:
        G is a power of two) and moves on while cum_k ≤ u, a step or two for any row.
        """
        rows = np.asarray(states, dtype=np.int64) * len(self._joint) + np.asarray(joint_actions, dtype=np.int64)
        if len(rows) == 0:
            return rows
        u = self._rng().random(len(rows))
        buckets = (u * GUIDE).astype(np.int64)
        try:  # (``take`` raises for a row beyond the table; rows not built yet have guide −1)
            k = self._guide.take(rows * GUIDE + buckets)
            ready = k.min() >= 0
        except IndexError:
            ready = False
        if not ready:
            self._build_rows(rows)
            k = self._guide.take(rows * GUIDE + buckets)
        cum = self._cum.reshape(-1)
        pos = rows * self._cum.shape[1] + k
        on = np.flatnonzero(cum.take(pos) <= u)  # the draws past their guide entry, moved on one by one
        while len(on):
            pos[on] += 1
            on = on[cum.take(pos[on]) <= u[on]]
        return self._next.reshape(-1).take(pos).astype(np.int64)

    def sample_counts(self, state: EnvState, joint_action: int, n: int) -> dict[EnvState, int]:
        """``n`` independent next states from (``state``, joint-action id) as ``{next_state: count}``:
        one ``rng().multinomial`` over the pair's cached distribution (the caller counts ``n``
        simulator steps). This is the draw of K samples per pair in BFS-ESTIMATE (Alg. 5).
        """
        row = self.state_index(state) * len(self._joint) + int(joint_action)
        if row >= len(self._guide) or self._guide[row, 0] < 0:
            self._build_rows(np.array([row], dtype=np.int64))
        probs = np.diff(self._cum[row], prepend=0.0)
        drawn = self._rng().multinomial(int(n), probs)
        out: dict[EnvState, int] = {}
        for k in np.flatnonzero(drawn).tolist():
            succ = self._states[int(self._next[row, k])]
            out[succ] = out.get(succ, 0) + int(drawn[k])
        return out


def indexed_transitions(
    game: TransitionModel, action_sizes: Sequence[int], rng: Callable[[], np.random.Generator]
) -> IndexedTransitions:
    """``IndexedTransitions`` over ``game.transition_distribution`` with joint actions in
    ``itertools.product`` order of ``action_sizes``."""
    return IndexedTransitions(
        game.transition_distribution, list(itertools.product(*(range(n) for n in action_sizes))), rng
    )
