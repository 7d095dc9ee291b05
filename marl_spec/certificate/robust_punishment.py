"""Robust punishment values: the coalition's min-max strategy against the worst model in the sets.

The punishment τ[j] of PUNSTRAT (§6.5.4) is the coalition's min-max strategy on M̃ × ℛ_j
(``nash.minmax``). Judged by the certificate, a deviation from π ⋈ τ is worth at most U_j
(``robust_dp``): at the ⊤ nodes, where τ plays, U_j is the value of the zero-sum game in which j
and nature (choosing P ∈ C(s, a) per step) both maximize against τ's fixed strategy. The τ that
makes this smallest is the min-max strategy of the *robust* stage games

    Ū_H(s, q)    = δ_r^j(s, q)
    W̄_t(s, a, q) = max_{P ∈ C(s, a)} Σ_{s'} P(s') Ū_{t+1}(s', q')            (q' = δ_u^j(s, q))
    Ū_t(s, q)    = δ_r^j(s, q) + max_x min_y xᵀ W̄_t(s, ·, q) y

(the rest cell of C(s, a) valued at the most any run read from q' can be worth,
``robust_dp.value_bounds_of_machine``). The sets are rectangular — one per (s, a), chosen
independently — so nature's choice sits inside each entry and every stage game stays an ordinary
matrix game, solved as today.

Soundness. On (★) of ``confidence`` the true P(s, a, ·) lies in C(s, a) for every pair, so for
every strategy of j against the robust τ̄, the true continuation value at (t, s, q) is at most
Ū_t(s, q) (induction on t: each true expectation is one of the choices the max ranges over, and τ̄
holds j's stage payoff to the robust game's value). Hence U_j computed with τ̄ bounds j's true best
deviation, as with any τ; and since τ̄ minimizes exactly the quantity U_j's ⊤ part is, U_j(τ̄) is
never above U_j(τ) for the point τ on the same sets.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from ..nash.matrix_game import ZeroSumSolver
from ..nash.minmax import PunisherValues, solve_deviated_game
from ..nash.punishment import PunishmentGames
from ..spectrl.reward_machine import RewardMachine
from .confidence import ConfidenceSets
from .robust_dp import pair_expectations, value_bounds_of_machine

__all__ = ["robust_expectation", "robust_punisher_values", "robust_punishment_games"]


def robust_expectation(
    sets: ConfidenceSets, rm: RewardMachine
) -> Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]]:
    """V ↦ per pair s·|A| + a and RM state q, max_{P ∈ C(s, a)} Σ_{s'} P(s') V(s', q): the robust
    expectation of ``nash.minmax.solve_deviated_game`` for deviator machine ``rm``."""
    _, hi = value_bounds_of_machine(rm)

    def expect(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return pair_expectations(sets, values, hi, maximize=True)

    return expect


def robust_punisher_values(
    games: PunishmentGames, sets: ConfidenceSets, agent: int, solver: ZeroSumSolver | None = None
) -> PunisherValues:
    """Ū, W̄ and the robust punishment τ̄[j] for deviator ``agent`` (module docstring)."""
    rm = games.machines[agent]
    return solve_deviated_game(games.model, rm, agent, solver=solver, expectation=robust_expectation(sets, rm))


def robust_punishment_games(
    games: PunishmentGames, sets: ConfidenceSets, solver: ZeroSumSolver | None = None
) -> PunishmentGames:
    """``games`` with every agent's V^⊤ and τ[j] replaced by the robust ones on ``sets``: the
    punishment of π ⋈ τ̄, whose certificate's U_j is never above that of the point τ."""
    if sets.num_pairs != games.model.num_states * games.model.num_joint_actions:
        raise ValueError(
            f"the confidence sets cover {sets.num_pairs} pairs, the model {games.model.num_states} states × "
            f"{games.model.num_joint_actions} joint actions: sets of another model"
        )
    tops = tuple(robust_punisher_values(games, sets, j, solver) for j in range(len(games.machines)))
    return PunishmentGames(games.model, games.machines, games.labels, tops)
