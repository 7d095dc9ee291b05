"""The settings of the promise-keeping planner (``PlannerConfig``) and its numerical tolerance."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TOLERANCE", "PlannerConfig"]

TOLERANCE = 1e-9
"""Slack of the planner's comparisons (margins, promises, thresholds)."""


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
            the buffer.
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
    margin_fraction: float = 0.5
    discount: float = 0.999
    confidence: float = 0.0
    smoothing: bool = True
