"""Rollout bounds on J_j within adaptive estimation (``certificate.rollout_bound``): fresh episodes of
the candidate π, drawn only once the bounds expected from them would certify it."""

from __future__ import annotations

import math
from collections.abc import Sequence

from ...certificate.certify import Certificate, raise_lower, with_rollout_bound
from ...certificate.rollout_bound import RolloutBound, rollout_bound
from ...markov.sampler import Sampler
from ...policy import JointPolicy
from ...spectrl.reward_machine import RewardMachine
from ..candidates import Candidate
from .rule import AdaptiveRule

__all__ = ["RolloutBounds"]


class RolloutBounds:
    """The rollout bounds of one adaptive run: one batch of ``rule.rollouts`` per candidate π (π is
    fixed by then), drawn the first time a round's robust bound does not certify it but the bounds
    expected from the rollouts would; at most one new candidate per round, so at most max_rounds + 1
    batches share ``rule.rollout_share`` · p. Until they are drawn, the expected bounds steer where
    the rounds sample (for U_j, where the rollouts will bound L_j).

    The rollouts draw from a child of the sampler's generator, spawned here.
    """

    def __init__(self, rule: AdaptiveRule, p: float, machines: Sequence[RewardMachine], horizon: int,
                 sampler: Sampler) -> None:
        self.rule, self.machines, self.horizon, self.sampler = rule, machines, horizon, sampler
        self.alpha = rule.rollout_alpha(p, len(machines))
        self.rng = sampler.rng.spawn(1)[0]
        self.drawn: list[tuple[Candidate, RolloutBound]] = []

    def bound_of(self, candidate: Candidate) -> RolloutBound | None:
        """The candidate's rollout bound if its batch was drawn."""
        return next((b for c, b in self.drawn if c is candidate), None)

    def expected(self, scores: Sequence[float]) -> list[float]:
        """What the rollouts are expected to give, from Ĵ_j on M̃: Ĵ_j less a Clopper-Pearson width,
        sqrt(2 Ĵ (1 − Ĵ) log(1/α) / N) + log(1/α) / N (a forecast, never a bound)."""
        z, n = math.log(1.0 / self.alpha), float(self.rule.rollouts)
        return [max(0.0, j - math.sqrt(2.0 * j * (1.0 - j) * z / n) - z / n) for j in scores]

    def floors(self, candidate: Candidate, scores: Sequence[float]) -> list[float]:
        """L^roll_j of the candidate if its rollouts were drawn, else what they are expected to give:
        the rounds sample for U_j where the rollouts will bound L_j."""
        bound = self.bound_of(candidate)
        return list(bound.lower) if bound is not None else self.expected(scores)

    def raise_lower(self, cert: Certificate, candidate: Candidate, policy: JointPolicy, scores: Sequence[float],
                    epsilon: float) -> Certificate:
        """``cert`` with the candidate's rollout bounds; they are drawn (once per candidate) only when
        the bounds expected from them would certify it now, since they cost N episodes."""
        bound = self.bound_of(candidate)
        if bound is None:
            expected = raise_lower(cert.bounds, self.expected(scores))
            if len(self.drawn) > self.rule.max_rounds or max(b.gain for b in expected) > epsilon:
                return cert
            with self.sampler.phase("evaluation"):
                bound = rollout_bound(self.sampler, policy, self.machines, horizon=self.horizon,
                                      rollouts=self.rule.rollouts, alpha=self.alpha, rng=self.rng)
            self.drawn.append((candidate, bound))
        return with_rollout_bound(cert, bound)
