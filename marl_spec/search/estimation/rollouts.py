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
    """The rollout bounds of one adaptive run: batches of fresh episodes of the candidate π (π is
    fixed by then), drawn when a round's robust bound does not certify π but the bounds expected
    from a batch would. A batch has ``rule.rollouts`` episodes, or ×4, ×16, … of that where the
    smaller ones are not expected to certify and its expected steps stay within ``rule.rollout_cost``
    × the samples drawn so far (``affordable``): the episodes' Clopper-Pearson width shrinks like
    1/√N, and a batch costs its episodes' steps only. A candidate whose batch did not certify it
    may get a larger one in a later round (its latest, largest batch bounds it). At most one batch
    per round, so at most max_rounds + 1 batches share ``rule.rollout_share`` · p. Until one
    certifies, the bounds expected from the largest affordable batch steer where the rounds sample
    (for U_j, where the rollouts will bound L_j).

    The rollouts draw from a child of the sampler's generator, spawned here.
    """

    GROWTH = 4
    """A batch's episodes: ``rule.rollouts`` × GROWTH^i."""

    def __init__(self, rule: AdaptiveRule, p: float, machines: Sequence[RewardMachine], horizon: int,
                 sampler: Sampler) -> None:
        self.rule, self.machines, self.horizon, self.sampler = rule, machines, horizon, sampler
        self.alpha = rule.rollout_alpha(p, len(machines))
        self.rng = sampler.rng.spawn(1)[0]
        self.drawn: list[tuple[Candidate, RolloutBound]] = []

    def bound_of(self, candidate: Candidate) -> RolloutBound | None:
        """The candidate's latest (largest) rollout bound, if a batch was drawn for it."""
        return next((b for c, b in reversed(self.drawn) if c is candidate), None)

    def affordable(self, samples: int) -> int:
        """The largest batch (``rule.rollouts`` × GROWTH^i, at least ``rule.rollouts``) whose expected
        steps stay within ``rule.rollout_cost`` × ``samples``: an episode is expected to take as many
        steps as the last batch's did on average (H before the first)."""
        steps = self.drawn[-1][1].samples / self.drawn[-1][1].rollouts if self.drawn else float(self.horizon)
        n = self.rule.rollouts
        while n * self.GROWTH * max(steps, 1.0) <= self.rule.rollout_cost * samples:
            n *= self.GROWTH
        return n

    def expected(self, scores: Sequence[float], rollouts: int | None = None) -> list[float]:
        """What a batch of ``rollouts`` episodes (default ``rule.rollouts``) is expected to give, from Ĵ_j
        on M̃: Ĵ_j less a Clopper-Pearson width, sqrt(2 Ĵ (1 − Ĵ) log(1/α) / N) + log(1/α) / N (a
        forecast, never a bound)."""
        z, n = math.log(1.0 / self.alpha), float(rollouts or self.rule.rollouts)
        return [max(0.0, j - math.sqrt(2.0 * j * (1.0 - j) * z / n) - z / n) for j in scores]

    def floors(self, candidate: Candidate, scores: Sequence[float], samples: int) -> list[float]:
        """L^roll_j of the candidate's batch where one was drawn, raised to what the largest batch
        affordable at ``samples`` is expected to give where that is larger: the rounds sample for
        U_j where the rollouts will bound L_j."""
        bound, top = self.bound_of(candidate), self.affordable(samples)
        if bound is not None and top <= bound.rollouts:  # no larger batch to come
            return list(bound.lower)
        hoped = self.expected(scores, top)
        return hoped if bound is None else [max(a, b) for a, b in zip(bound.lower, hoped)]

    def raise_lower(self, cert: Certificate, candidate: Candidate, policy: JointPolicy, scores: Sequence[float],
                    epsilon: float, samples: int) -> Certificate:
        """``cert`` with the candidate's rollout bounds. A new batch (larger than the candidate's last)
        is drawn only when its expected bounds would certify the candidate now, the smallest such
        batch that is affordable at ``samples``, since a batch costs its episodes."""
        bound = self.bound_of(candidate)
        current = with_rollout_bound(cert, bound) if bound is not None else cert
        if current.certifies(epsilon) or len(self.drawn) > self.rule.max_rounds:
            return current
        n, top = self.rule.rollouts, self.affordable(samples)
        if bound is not None:
            n = bound.rollouts * self.GROWTH
        while n <= top and max(b.gain for b in raise_lower(current.bounds, self.expected(scores, n))) > epsilon:
            n *= self.GROWTH
        if n > top:
            return current
        with self.sampler.phase("evaluation"):
            bound = rollout_bound(self.sampler, policy, self.machines, horizon=self.horizon, rollouts=n,
                                  alpha=self.alpha, rng=self.rng)
        self.drawn.append((candidate, bound))
        return with_rollout_bound(cert, bound)
