"""Normal-form games of n players: payoff arrays, regret, pure equilibria and IESDS.

A game is a payoff array ``u`` of shape (n, |A_1|, …, |A_n|): ``u[i][a]`` is player i's payoff
for the joint action a; a mixed profile σ is one probability vector per player. These kernels
serve the general-sum step games of NVI (``baselines.general_sum``), beside the zero-sum stage
games of ``matrix_game``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ..types import JointActionTuple

__all__ = [
    "TOL", "FloatArray", "own_action_values", "max_regret", "joint_distribution", "pure_equilibria",
    "eliminate_dominated", "pure_strategies",
]

FloatArray = npt.NDArray[np.float64]

TOL = 1e-9
"""Payoff comparisons (best responses, domination, welfare ties)."""


def own_action_values(u_i: FloatArray, i: int, strategies: Sequence[FloatArray]) -> FloatArray:
    """Player i's expected payoff of each of its pure actions against the others' mixtures."""
    values = np.moveaxis(u_i, i, 0)
    for j in reversed(range(len(strategies))):
        if j == i:
            continue
        values = values @ strategies[j]  # contracts the last remaining axis (player j)
    return values


def max_regret(payoffs: FloatArray, strategies: Sequence[FloatArray]) -> float:
    """max_i [max_{a_i} u_i(a_i, σ_−i) − u_i(σ)]: 0 exactly at a Nash equilibrium."""
    worst = 0.0
    for i in range(payoffs.shape[0]):
        values = own_action_values(payoffs[i], i, strategies)
        worst = max(worst, float(values.max() - values @ strategies[i]))
    return worst


def joint_distribution(strategies: Sequence[FloatArray]) -> FloatArray:
    """The product distribution of independent mixtures, over joint actions in lexicographic order."""
    joint = np.ones(())
    for s in strategies:
        joint = np.multiply.outer(joint, s)
    return joint.reshape(-1)


def pure_equilibria(payoffs: FloatArray, tol: float = TOL) -> list[JointActionTuple]:
    """Every pure Nash equilibrium (lexicographic order), as pygambit's ``enumpure_solve`` finds them."""
    mask = np.ones(payoffs.shape[1:], dtype=bool)
    for i in range(payoffs.shape[0]):
        mask &= payoffs[i] >= payoffs[i].max(axis=i, keepdims=True) - tol
    return [tuple(int(x) for x in a) for a in zip(*np.nonzero(mask))]


def eliminate_dominated(payoffs: FloatArray, tol: float = TOL) -> list[npt.NDArray[np.int64]]:
    """IESDS: the surviving actions of each player after iterated strict domination by pure strategies
    (the equilibrium set is unchanged)."""
    alive = [np.arange(m) for m in payoffs.shape[1:]]
    n = payoffs.shape[0]
    changed = True
    while changed:
        changed = False
        sub = payoffs[np.ix_(np.arange(n), *alive)]
        for i in range(n):
            if len(alive[i]) == 1:
                continue
            rows = np.moveaxis(sub[i], i, 0).reshape(len(alive[i]), -1)
            # dominates[b, a]: b is strictly better than a against every profile of the others
            dominates = np.all(rows[:, None, :] > rows[None, :, :] + tol, axis=2)
            dominated = dominates.any(axis=0)
            if dominated.any():
                alive[i] = alive[i][~dominated]
                changed = True
                break
    return alive


def pure_strategies(shape: Sequence[int], action: Sequence[int]) -> tuple[FloatArray, ...]:
    """The joint action ``action`` as one point-mass mixture per player (``shape``: the action counts)."""
    out = []
    for m, a in zip(shape, action):
        s = np.zeros(m)
        s[a] = 1.0
        out.append(s)
    return tuple(out)
