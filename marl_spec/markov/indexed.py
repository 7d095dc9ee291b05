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

__all__ = ["IndexedTransitions", "indexed_transitions"]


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
        self._built = np.zeros(0, dtype=bool)
        self._next = np.zeros((0, 1), dtype=np.int64)
        self._cum = np.ones((0, 1), dtype=np.float64)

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
        if need > len(self._built):
            cap = max(need, 2 * len(self._built), 64 * n_joint)
            grow = cap - len(self._built)
            self._built = np.concatenate([self._built, np.zeros(grow, dtype=bool)])
            width = self._next.shape[1]
            self._next = np.concatenate([self._next, np.zeros((grow, width), dtype=np.int64)])
            self._cum = np.concatenate([self._cum, np.ones((grow, width))])
        for row in np.unique(rows[~self._built[rows]]).tolist():
            sid, aid = divmod(row, n_joint)
            outcomes, cumulative = self._table(self._states[sid], self._joint[aid])
            width = self._next.shape[1]
            if len(outcomes) > width:
                extra = len(outcomes) - width
                self._next = np.concatenate([self._next, np.repeat(self._next[:, -1:], extra, axis=1)], axis=1)
                self._cum = np.concatenate([self._cum, np.ones((len(self._cum), extra))], axis=1)
                width = len(outcomes)
            ids = [self.state_index(o) for o in outcomes]
            self._next[row, : len(ids)] = ids
            self._next[row, len(ids) :] = ids[-1]
            self._cum[row, : len(ids)] = cumulative
            self._cum[row, len(ids) - 1 :] = 1.0
            self._built[row] = True

    def sample_indexed(
        self, states: npt.NDArray[np.int64], joint_actions: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.int64]:
        """One next-state id per (state id, joint-action id) pair, all drawn at once with one
        ``rng().random(n)`` (the caller counts ``n`` simulator steps)."""
        rows = np.asarray(states, dtype=np.int64) * len(self._joint) + np.asarray(joint_actions, dtype=np.int64)
        if len(rows) == 0:
            return rows
        if int(rows.max()) >= len(self._built) or not self._built[rows].all():
            self._build_rows(rows)
        u = self._rng().random(len(rows))
        cum = self._cum[rows]
        k = (u[:, None] >= cum).sum(axis=1)
        np.minimum(k, cum.shape[1] - 1, out=k)
        return self._next[rows, k]


def indexed_transitions(
    game: Any, action_sizes: Sequence[int], rng: Callable[[], np.random.Generator]
) -> IndexedTransitions:
    """``IndexedTransitions`` over ``game.transition_distribution`` with joint actions in
    ``itertools.product`` order of ``action_sizes``."""
    return IndexedTransitions(
        game.transition_distribution, list(itertools.product(*(range(n) for n in action_sizes))), rng
    )
