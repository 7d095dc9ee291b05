"""The true model instead of an estimate (``SearchConfig.model="exact"``): M̃ = M, no simulator step."""

from __future__ import annotations

from dataclasses import dataclass

from ...markov.estimate import exact_model
from ..candidates import CandidateContext
from .stage import Estimate, Proposer, solve_punishment

__all__ = ["ExactModel"]


@dataclass(frozen=True)
class ExactModel:
    """BFS over the game's ``transition_distribution`` (``markov.estimate.exact_model``): every value
    computed on the model is exact, and there is no estimation error to certify."""

    def estimate(self, context: CandidateContext, propose: Proposer) -> Estimate:
        """M and its punishment games, K = 0 (``propose`` is not asked).

        Raises:
            StateBudgetExceeded: more than ``config.max_states`` reachable states.
            GameModelError: a ``transition_distribution`` that is not a probability distribution.
        """
        model = exact_model(context.sampler, horizon=context.horizon, max_states=context.config.max_states)
        return Estimate(solve_punishment(context, model), 0)
