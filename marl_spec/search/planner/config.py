"""The settings of the promise-keeping planner (``PlannerConfig``, ``SearchConfig.planner``) and its
numerical tolerance."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = ["EXACT_MARGIN_FRACTION", "SAMPLED_MARGIN_FRACTION", "TOLERANCE", "PlannerConfig"]

TOLERANCE = 1e-9
"""Slack of the planner's comparisons (margins, promises, thresholds)."""

SAMPLED_MARGIN_FRACTION = 0.5
"""``margin_fraction`` on M̃ from samples unless set: half of ε − δ is left to absorb M̃'s error."""

EXACT_MARGIN_FRACTION = 1.0
"""``margin_fraction`` on the true model (``model="exact"``) unless set: no estimation error of M̃ is
left for a margin to absorb, so the constraints use the whole ε − δ (measured on Intersection φ2:
welfare 0.746 with it, 0.741 with the sampled 0.5, both exact ε-Nash equilibria)."""


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the promise-keeping planner.

    Attributes:
        levels: promise levels w of the options "best welfare with J^j ≥ w", kept for every agent
            whose incentive constraint can bind (A^j − margin > 0 at some reachable node).
        swap_rounds: greedy swap rounds per (node, action) when one swap does not close the deficits.
        max_candidates: how many distinct root options to return as candidates.
        margin_fraction: where the planner keeps its constraints with the values on M̃ as estimated
            (no pessimism, or where no plan keeps the pessimistic ones) it keeps h^j ≤ margin_fraction
            · (ε − δ) (VERIFYNASH still accepts up to ε − δ): what is left over absorbs the estimation
            error of M̃. The pessimistic constraints use the whole ε − δ: their confidence bound is
            the buffer. None (the default): by the model, ``SAMPLED_MARGIN_FRACTION`` (0.5) on M̃
            from samples and ``EXACT_MARGIN_FRACTION`` (1.0) on the true model (``fraction_on``); a
            value set is used on either.
        discount: the welfare objective (not the constraints) discounts each step by this factor.
            A tie-breaker: among plans of (nearly) equal welfare on M̃ it prefers those finishing
            sooner. A plan that waits because M̃ happens to show a move as certain (all K samples
            succeeded) loses in the real game, where the move can still fail.
        confidence: β > 0 keeps the incentive constraints and the promises *with confidence*: on a
            lower bound Ĵ of the continuation values (every one-step expectation E_P̃[J] it is built
            from lowered by β standard errors sqrt(Var_P̃(J) / n(s, a)), n(s, a) the pair's samples,
            and smoothed as below) against an upper bound of the deviation values (each W^j raised
            by β standard errors), with the whole ε − δ. Where no plan keeps them, the node keeps
            the constraints on M̃ as estimated (``margin_fraction``). 0: always on M̃ as estimated.
        smoothing: whether the objective moves each pair's Good–Turing unseen mass (outcomes seen
            once / n(s, a)) from P̃(s, a, ·) to a uniform distribution over the node's successors
            under any joint action (their values; 0 where a successor has no plan): successors a
            pair's samples happened to miss count in proportion to how often that pair's samples met
            something new, so among plans of equal welfare on M̃ those that stay away from what M̃
            shows next to them (a collision a step away) win.
        The values VERIFYNASH checks are never the pessimistic ones: each plan keeps its constraints
        on values that lie below M̃'s (or on M̃'s), so it passes VERIFYNASH on M̃.
    """

    levels: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 0.6, 0.9)
    swap_rounds: int = 4
    max_candidates: int = 1
    margin_fraction: float | None = None
    discount: float = 0.999
    confidence: float = 0.0
    smoothing: bool = True

    def fraction_on(self, exact: bool) -> float:
        """``margin_fraction`` as used on the true model (``exact``) or on M̃ from samples."""
        if self.margin_fraction is not None:
            return float(self.margin_fraction)
        return EXACT_MARGIN_FRACTION if exact else SAMPLED_MARGIN_FRACTION

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of its range (``planner.<name>``)."""
        for name, least in (("swap_rounds", 0), ("max_candidates", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
                raise ValueError(f"planner.{name} must be an integer ≥ {least}, got {value!r}")
        if not isinstance(self.levels, tuple) or not all(_number_in(w, 0.0, 1.0) for w in self.levels):
            raise ValueError(f"planner.levels must be a tuple of numbers in [0, 1], got {self.levels!r}")
        fraction = self.margin_fraction
        if fraction is not None and not (_number_in(fraction, 0.0, 1.0) and fraction > 0):
            raise ValueError(f"planner.margin_fraction must be in (0, 1] or None (by the model), got {fraction!r}")
        if not (_number_in(self.discount, 0.0, 1.0) and self.discount > 0):
            raise ValueError(f"planner.discount must be in (0, 1], got {self.discount!r}")
        if not _number_in(self.confidence, 0.0, math.inf) or math.isinf(self.confidence):
            raise ValueError(f"planner.confidence must be a finite number ≥ 0, got {self.confidence!r}")
        if not isinstance(self.smoothing, bool):
            raise ValueError(f"planner.smoothing must be True or False, got {self.smoothing!r}")  # noqa: TRY004


def _number_in(value: object, low: float, high: float) -> bool:
    """Whether ``value`` is a real number (not a bool) in [low, high]."""
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and low <= float(value) <= high
