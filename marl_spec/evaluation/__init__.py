"""Evaluation of any joint policy: J_i, best responses and ε_min (§6.7).

**Exact** (the project's ground truth, ``exact``), for games with ``transition_distribution``:
dynamic programming over (state, policy memory, DFA state of φ_i, t) with the true model; no
simulator step is taken.

**Learned** (the thesis' way, ``learned``): J_i by Monte Carlo, br_i by tabular Q-learning
against the fixed policy (its memory tracked), every step counted by a ``Sampler``.

Imports point one way: ``result`` ← ``exact``, ``learned`` ← this package face.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from ..lazy import lazy_face
from ..markov.protocols import RestorableGame, has_transition_model
from ..policy import JointPolicy
from ..validation import check_seed, positive_int

if TYPE_CHECKING:
    import numpy as np

    from ..spectrl.ast import Spec
    from ..types import AgentID
    from .exact import BestResponse, exact_best_response, exact_scores
    from .learned import learned_scores
    from .result import Evaluation

__all__ = ["BestResponse", "Evaluation", "evaluate", "exact_best_response", "exact_scores", "learned_scores"]


def evaluate(
    game: RestorableGame,
    specs: Mapping[AgentID, Spec],
    policy: JointPolicy,
    *,
    exact: bool | None = None,
    episodes: int = 500,
    br_steps: int = 300_000,
    seed: int | np.random.Generator | None = 0,
) -> Evaluation:
    """Evaluate ``policy``: J_i, best-response values and ε_min = max_i J_i(π₋ᵢ, br_i) − J_i(π).

    Args:
        game: the game (exact evaluation needs its ``transition_distribution``).
        specs: one spec per agent.
        policy: any ``JointPolicy`` (HIGHNASHSEARCH's, NVI's, MAQRM's, your own).
        exact: True = dynamic programming on the true model (``exact_scores``); False = the
            thesis' learned evaluation (``learned_scores``: Monte Carlo and Q-learning best
            responses, ``episodes`` rollouts and ``br_steps`` steps each); None = exact when the
            game has a true model.
        seed: seeds the learned evaluation.

    ``episodes``, ``br_steps`` and ``seed`` are checked for either evaluation.

    Raises:
        ValueError: ``exact``, ``episodes``, ``br_steps`` or ``seed`` of the wrong kind or range.
        GameCapabilityError: ``exact=True`` on a game without a true model.
    """
    if exact is not None and not isinstance(exact, bool):
        raise ValueError(f"exact must be True, False or None, got {exact!r}")
    positive_int("episodes", episodes)  # checked whichever evaluation runs: a bad value is refused, not ignored
    positive_int("br_steps", br_steps)
    check_seed(seed)
    if exact is None:
        exact = has_transition_model(game)
    if exact:
        from .exact import exact_scores

        return exact_scores(game, specs, policy)
    from .learned import learned_scores

    return learned_scores(game, specs, policy, episodes=episodes, br_steps=br_steps, seed=seed)


__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["BestResponse", "exact_best_response", "exact_scores"], ".exact"),
    **dict.fromkeys(["learned_scores"], ".learned"),
    **dict.fromkeys(["Evaluation"], ".result"),
})
