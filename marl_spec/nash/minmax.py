"""Min-max value iteration on the deviated part of the punishment game (§6.5.4, Thm. 6.8).

In the punishment game ℳ̃_j^π (states S̃ × M × Q_j × {⊥, ⊤}, horizon H + 1) the ⊤ states —
agent j has deviated — have transitions and rewards that do not depend on the policy
memory m: the coalition −j now chooses its joint action freely, P̃ is the estimated model
and R_j((s, m, q, ⊤)) = δ_r^j(s, q). Their values V^⊤_t(s, q) therefore depend only on
(M̃, ℛ_j), not on the candidate π, and are computed once per agent and reused for every
candidate (``PunisherValues``). With q' = δ_u^j(s, q) (the machine reads s, whatever the
action):

    V^⊤_H(s, q)  = δ_r^j(s, q)
    W_t(s, a, q) = Σ_{s'} P̃(s, a, s') · V^⊤_{t+1}(s', q')                    (t < H)
    V^⊤_t(s, q)  = δ_r^j(s, q) + max_x min_y  xᵀ W_t(s, ·, q) y              (zero-sum stage game)

where the stage game's rows are j's actions and its columns the coalition's joint actions.
The coalition's optimal y at (t, s, q) is the punishment strategy τ[j] (PUNSTRAT).
Stage games with a pure saddle point are resolved in one vectorized pass; the others go
to ``ZeroSumSolver`` (closed forms for 2 × N and N × 2, HiGHS otherwise, each distinct
matrix solved once), those of one step t in one call (``ZeroSumSolver.solve_many``).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..markov.empirical import EmpiricalGame
from ..spectrl.reward_machine import RewardMachine
from .matrix_game import ZeroSumSolver

__all__ = ["PunisherValues", "solve_deviated_game"]

_SADDLE_TOL = 1e-12
_SUPPORT_TOL = 1e-12
"""Coalition actions of a mixed τ[j] with probability above this are its support."""


@dataclass
class PunisherValues:
    """V^⊤, W and the coalition's min-max strategies for deviator j on M̃ × ℛ_j.

    Attributes:
        agent: index of the deviator j in the model's agent order.
        values: V^⊤, shape (H+1, |S̃|, |Q_j|).
        after: W, shape (H, |S̃|, |A|, |Q_j|): expected V^⊤_{t+1} after joint action a.
        reward: δ_r^j(s, q), shape (|S̃|, |Q_j|).
        next_q: δ_u^j(s, q), shape (|Q_j|, |S̃|).
        coalition_actions: the coalition's joint actions (tuples over the other agents, in order).
        pure: the coalition's action index where a pure action is optimal, shape (H, |S̃|, |Q_j|).
        mixed: (t, s, q) → the coalition's mixed strategy where no pure action is optimal.
        stage_games / lp_solved: stage games considered / distinct non-saddle games solved.
    """

    agent: int
    values: npt.NDArray[np.float64]
    after: npt.NDArray[np.float64]
    reward: npt.NDArray[np.int64]
    next_q: npt.NDArray[np.int64]
    coalition_actions: list[tuple[int, ...]]
    pure: npt.NDArray[np.int64]
    mixed: dict[tuple[int, int, int], npt.NDArray[np.float64]] = field(default_factory=dict)
    stage_games: int = 0
    non_saddle: int = 0
    _mixed_keys: dict[int, tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]] = field(
        default_factory=dict, repr=False, compare=False)

    def strategy(self, t: int, s: int, q: int) -> dict[tuple[int, ...], float]:
        """τ[j] at (t, s, q): the coalition's distribution over its joint actions."""
        y = self.mixed.get((t, s, q))
        if y is None:
            return {self.coalition_actions[int(self.pure[t, s, q])]: 1.0}
        return {self.coalition_actions[k]: float(p) for k, p in enumerate(y) if p > _SUPPORT_TOL}

    def coalition_offsets(self, action_sizes: Sequence[int]) -> npt.NDArray[np.int64]:
        """Per coalition joint action (``coalition_actions`` order), what it adds to a joint-action
        index (mixed radix over ``action_sizes``; the deviator's digit is left 0)."""
        strides = [int(np.prod(action_sizes[k + 1 :], dtype=np.int64)) for k in range(len(action_sizes))]
        others = [k for k in range(len(action_sizes)) if k != self.agent]
        return np.array([sum(c * strides[k] for k, c in zip(others, co)) for co in self.coalition_actions],
                        dtype=np.int64).reshape(-1)

    def play(
        self, t: int, s: npt.NDArray[np.int64], q: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """τ[j] at the ⊤ states (t, s[i], q[i]), flat: per state and coalition action of its support,
        (the position i, the action's index in ``coalition_actions``, its probability). The states
        with a pure strategy come first, in input order, then the mixed ones, in input order, each
        with the actions of its support (probability > 1e-12) in increasing order."""
        s, q = np.asarray(s, dtype=np.int64), np.asarray(q, dtype=np.int64)
        keys, strategies = self._mixed_at(t)
        code = s * self.next_q.shape[0] + q
        at = np.minimum(np.searchsorted(keys, code), max(len(keys) - 1, 0))
        is_mixed = keys[at] == code if len(keys) else np.zeros(len(s), dtype=bool)
        pure = np.flatnonzero(~is_mixed)
        mixed = np.flatnonzero(is_mixed)
        row, col = np.nonzero(strategies[at[mixed]] > _SUPPORT_TOL)  # by state, then action
        pos = np.concatenate([pure, mixed[row]])
        act = np.concatenate([self.pure[t, s[pure], q[pure]], col]).astype(np.int64)
        prob = np.concatenate([np.ones(len(pure)), strategies[at[mixed][row], col]]).astype(np.float64)
        return pos, act, prob

    def _mixed_at(self, t: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """The mixed strategies of step t: their codes s·|Q_j| + q, sorted, and the strategies in that
        order, one row each (computed for every t at the first call)."""
        if not self._mixed_keys:
            nq, width = self.next_q.shape[0], len(self.coalition_actions)
            by_t: dict[int, list[tuple[int, npt.NDArray[np.float64]]]] = {tt: [] for tt in range(len(self.pure))}
            for (tt, si, qi), y in self.mixed.items():
                by_t.setdefault(tt, []).append((si * nq + qi, y))
            for tt, entries in by_t.items():
                entries.sort(key=lambda entry: entry[0])
                keys = np.array([k for k, _ in entries], dtype=np.int64)
                rows = np.array([y for _, y in entries], dtype=np.float64).reshape(len(entries), width)
                self._mixed_keys[tt] = (keys, rows)
        found = self._mixed_keys.get(t)
        if found is None:  # a step past the horizon: nothing mixed
            found = (np.zeros(0, dtype=np.int64), np.zeros((0, len(self.coalition_actions))))
        return found


def solve_deviated_game(
    model: EmpiricalGame, rm: RewardMachine, agent: int, *, solver: ZeroSumSolver | None = None,
    tick: Callable[[], None] | None = None,
    expectation: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
) -> PunisherValues:
    """Min-max value iteration over t = H … 0 for the ⊤ states of deviator ``agent`` (``tick()``
    after each step t, for progress reports).

    ``expectation`` maps V^⊤_{t+1} (|S̃|, |Q_j|) to the expected next values per pair s·|A| + a and
    column q (|S̃|·|A|, |Q_j|); default Σ_{s'} P̃(s, a, s') V^⊤_{t+1}(s', q). A robust one (the largest
    expectation over a confidence set, ``certificate.robust_punishment``) gives the robust min-max
    values and the punishment that minimizes them."""
    solver = solver or ZeroSumSolver()
    horizon = model.horizon
    num_s, num_a, num_q = model.num_states, model.num_joint_actions, rm.size
    sizes = model.action_sizes
    labels = rm.labels_of(model.states)
    next_q = rm.table[:, labels]  # (Q, S)
    reward = rm.reward_table[:, labels].T.copy()  # (S, Q)
    values = np.zeros((horizon + 1, num_s, num_q))
    values[horizon] = reward
    after = np.zeros((horizon, num_s, num_a, num_q))
    pure = np.zeros((horizon, num_s, num_q), dtype=np.int64)
    others = [k for k in range(len(sizes)) if k != agent]
    coalition_actions = list(itertools.product(*(range(sizes[k]) for k in others)))
    a_j, a_c = sizes[agent], len(coalition_actions)
    idx = np.broadcast_to(next_q.T[:, None, :], (num_s, num_a, num_q))
    matrix = model.matrix
    mixed: dict[tuple[int, int, int], npt.NDArray[np.float64]] = {}
    non_saddle = 0
    for t in range(horizon - 1, -1, -1):
        nxt = values[t + 1]
        ev = np.asarray(matrix @ nxt if expectation is None else expectation(nxt)).reshape(num_s, num_a, num_q)
        w = np.take_along_axis(ev, idx, axis=2)
        after[t] = w
        # stage games M[s, q, a_j, a_c]
        m = w.reshape(num_s, *sizes, num_q)
        m = np.moveaxis(m, 1 + agent, 1).reshape(num_s, a_j, a_c, num_q).transpose(0, 3, 1, 2)
        col_max = m.max(axis=2)  # (S, Q, A_c)
        upper = col_max.min(axis=2)
        lower = m.min(axis=3).max(axis=2)
        val = upper.copy()
        pure[t] = col_max.argmin(axis=2)
        rest_s, rest_q = np.nonzero(upper - lower > _SADDLE_TOL)
        non_saddle += len(rest_s)
        for s, q, sol in zip(rest_s.tolist(), rest_q.tolist(), solver.solve_many(m[rest_s, rest_q])):
            val[s, q] = sol.value
            if sol.col_is_pure:
                pure[t, s, q] = int(np.argmax(sol.col_strategy))
            else:
                mixed[(t, s, q)] = sol.col_strategy
        values[t] = reward + val
        if tick is not None:
            tick()
    return PunisherValues(
        agent=agent,
        values=values,
        after=after,
        reward=reward,
        next_q=next_q,
        coalition_actions=coalition_actions,
        pure=pure,
        mixed=mixed,
        stage_games=horizon * num_s * num_q,
        non_saddle=non_saddle,
    )
