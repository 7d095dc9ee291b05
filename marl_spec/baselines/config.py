"""The settings of the two baselines of §6.7.2, NVI (Alg. 7) and MAQRM (Alg. 8), and their checks.

Every default is written once, here: ``nash_value_iteration``'s and ``maqrm``'s keyword defaults
read these fields, and ``marl-search bench --set nvi.KEY=…`` / ``--set maqrm.KEY=…`` knows the
settings by them. Where the caller sets no budget, the game's own (``default_nvi_samples``,
``default_maqrm_steps``: ``markov.protocols.GameDefaults``) is used, else the default here;
the thesis' per-spec budgets are in ``marl_spec.published``.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
from dataclasses import dataclass

from ..learning.config import QLearningConfig
from ..markov.budget import DEFAULT_MAX_STATES
from ..markov.protocols import RestorableGame, game_default
from ..validation import in_range, positive_int, positive_number

__all__ = ["DEFAULT_MAQRM_STEPS", "DEFAULT_NVI_SAMPLES", "MAQRMConfig", "NVIConfig"]

DEFAULT_NVI_SAMPLES = 2000
"""K when neither the caller nor the game (``default_nvi_samples``) sets one."""

DEFAULT_MAQRM_STEPS = 2_000_000
"""N when neither the caller nor the game (``default_maqrm_steps``) sets one."""


@dataclass(frozen=True)
class NVIConfig:
    """Every setting of one NVI run (Alg. 7)."""

    samples_per_pair: int | None = None
    """K of BFS-ESTIMATE per (state, joint action); None: the game's ``default_nvi_samples``, else 2000."""
    step_timeout: float = 2.0
    """Hard wall-clock limit (s) of one pygambit call on one step game."""
    solver_budget: float | None = None
    """Total seconds the full equilibrium enumeration may use (None: no limit)."""
    max_states: int = DEFAULT_MAX_STATES
    """BFS-ESTIMATE stops with ``StateBudgetExceeded`` beyond this many states."""
    regret_tol: float = 1e-6
    """A solver's profile counts as an equilibrium when its max regret is below this."""
    worker_start_method: str | None = None
    """Multiprocessing start method of the step-game worker (None: "fork" where available)."""

    def checked(self, game: RestorableGame) -> NVIConfig:
        """These settings for ``game`` (K resolved), as numbers of the right type.

        Raises:
            ValueError: a setting out of range, naming it, the range and the value.
        """
        k = self.samples_per_pair
        if k is None:
            k = game_default(game, "default_nvi_samples", DEFAULT_NVI_SAMPLES)
        methods = multiprocessing.get_all_start_methods()
        if self.worker_start_method is not None and self.worker_start_method not in methods:
            raise ValueError(f"worker_start_method must be one of {', '.join(methods)} or None, "
                             f"got {self.worker_start_method!r}")
        budget = self.solver_budget
        return dataclasses.replace(
            self,
            samples_per_pair=positive_int("samples_per_pair", k),
            step_timeout=positive_number("step_timeout", self.step_timeout),
            solver_budget=None if budget is None else in_range("solver_budget", budget, 0.0, math.inf),
            max_states=positive_int("max_states", self.max_states),
            regret_tol=positive_number("regret_tol", self.regret_tol),
        )


@dataclass(frozen=True)
class MAQRMConfig:
    """Every setting of one MAQRM run (Alg. 8); the learning rates are the published ones of
    ``QLearningConfig``."""

    steps: int | None = None
    """The simulator-step budget N; None: the game's ``default_maqrm_steps``, else 2,000,000."""
    exploration: float = QLearningConfig.exploration
    """ε of ε-greedy."""
    learning_rate: float = QLearningConfig.learning_rate
    """α."""
    discount: float = QLearningConfig.discount
    """γ."""
    envs: int = 64
    """Episodes run in lockstep on the vectorized simulator (1 = Alg. 8 verbatim)."""
    rollouts: int = QLearningConfig.rollouts
    """Greedy-policy episodes for the Monte-Carlo estimate of J_i."""

    def checked(self, game: RestorableGame) -> MAQRMConfig:
        """These settings for ``game`` (N resolved), as numbers of the right type.

        Raises:
            ValueError: a setting out of range, naming it, the range and the value.
        """
        steps = self.steps
        if steps is None:
            steps = int(game_default(game, "default_maqrm_steps", DEFAULT_MAQRM_STEPS))
        return dataclasses.replace(
            self,
            steps=positive_int("steps", steps, what=" (the simulator-step budget N)"),
            exploration=in_range("exploration", self.exploration, 0.0, 1.0),
            learning_rate=in_range("learning_rate", self.learning_rate, 0.0, 1.0, low_open=True),
            discount=in_range("discount", self.discount, 0.0, 1.0, low_open=True),
            envs=positive_int("envs", self.envs),
            rollouts=positive_int("rollouts", self.rollouts),
        )
