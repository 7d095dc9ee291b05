"""The settings of adaptive BFS-ESTIMATE (``search.estimation.adaptive``): one rule for every game."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = ["AdaptiveRule"]


@dataclass(frozen=True)
class AdaptiveRule:
    """The adaptive estimation rule (one rule for every game).

    Attributes:
        base: samples per (state, joint action) of the first BFS-ESTIMATE (at least 2: a tenth of
            them, at least one, fixes the cells of each pair's confidence set, the rest are held out).
        budget_factor: the total may grow to this multiple of the first BFS-ESTIMATE's samples while
            certification is in reach (120: on average 3 × the published K = 2000 per pair, spent
            where the certificate needs it).
        estimate_factor: the budget of ``sample_budget="verify"``, and the one a certifying run falls
            back to once a forecast with the whole certification budget left still exceeds ε: the
            rounds then only improve M̃ where the candidate's values depend on it.
        verify_rounds: refinement rounds of ``sample_budget="verify"`` (each costs a verification and
            the occupancy pass over π ⋈ τ's nodes, so a small budget is spent in few rounds).
        growth: a refined pair's sample count is multiplied by this factor.
        max_rounds: refinement rounds at most.
        max_level: a pair's samples grow to at most base · growth^max_level (its levels: base · growth^i,
            i ≤ max_level, declared before the first draw). A cap spreads a round's samples over more
            pairs (measured on Intersection φ5, seed 0: with pairs allowed up to growth^8, one round put
            its 9.2M samples on 54 pairs and ε̄ stayed at 0.058 for two more rounds, 48M samples in all;
            with the cap at growth^6, 9.2M in all).
        switch_margin: a round's new best candidate replaces the one being refined only when its
            welfare on M̃ is higher by more than this (or the old one no longer passes VERIFYNASH):
            samples spent certifying a candidate are not thrown away for a statistical tie.
        keep_gain: ... unless, on the refined M̃, its largest gain dev_j − Ĵ_j exceeds keep_gain · ε:
            ε̄ cannot fall below the real gain, so a candidate the better model shows to sit near ε
            is not worth certifying (the planner keeps new ones at ≤ (ε − δ)/2 on M̃).
        forecasts: chunks a round's samples are planned in at most (``plan_refinements``).
        forecast_work: ... and at most forecast_work × (the samples being planned) / (the work of one
            forecast: the robust DP's cell entries × Σ_j |Q_j|): where one forecast costs more than
            drawing the samples it places (large models), a round is planned in fewer chunks.
        aim: a round plans for a forecast ε̄ ≤ aim · ε.
        judge_after: from this round on, a forecast with the whole remaining budget decides whether
            certification is in reach (earlier models are too coarse to forecast from).
        give_up: ... it is out of reach when that forecast exceeds give_up · ε (forecasts plan
            greedily in a few chunks, so they overshoot what the rounds then reach).
        rollouts: a round that samples for ε̄ (``sample_budget`` other than ``"verify"``) whose robust
            bound does not certify draws at least this many fresh rollouts of its candidate π (when
            they are expected to certify it), and bounds J_j from below by them as well
            (``certificate.rollout_bound``): the robust L_j loses the sets' width at every step of
            π's run, the rollouts only a Clopper-Pearson width that vanishes near J_j = 1. 0: no rollouts.
        rollout_cost: ... or ×4, ×16, … as many, where the smaller batch is not expected to certify π and
            the larger one's expected steps stay within this multiple of the samples drawn so far
            (``rollouts.RolloutBounds``; 0: always ``rollouts``, one batch per candidate).
        rollout_share: ... the share of p those bounds get (α = share · p / ((max_rounds + 1) · n)
            per batch and agent, at most one batch per round); the sets get the rest.
        factored: for a game that declares ``FactoredTransitions``, a certifying run builds its sets
            from the draws pooled per agent and factor key (``certificate.factored``) instead of per
            joint pair.
        robust_punishment: a run that samples for ε̄ punishes with the robust min-max strategy τ̄ on
            the confidence sets (``certificate.robust_punishment``) instead of M̃'s point one: the
            certificate's U_j is then never larger, at the cost of one more value iteration per round
            whose robust stage games rarely have a pure saddle point (off by default: on Intersection
            φ2, seed 1, ε̄ 0.0258 instead of 0.0262 for 2.3× the time of the round).
        round_growth: a round that samples for ε̄ draws at most this multiple of the samples drawn so far. The first
            rounds' models are coarse, their best candidate is often replaced once a round has shown
            where its values were wrong, and samples spent certifying it are lost; geometric rounds
            bound that loss to the last round's share.
    """

    base: int = 50
    budget_factor: float = 120.0
    estimate_factor: float = 4.0
    verify_rounds: int = 2
    growth: int = 4
    max_rounds: int = 8
    max_level: int = 6
    switch_margin: float = 0.02
    keep_gain: float = 0.6
    forecasts: int = 6
    forecast_work: float = 3.0
    aim: float = 0.8
    judge_after: int = 2
    give_up: float = 2.0
    rollouts: int = 10_000
    rollout_cost: float = 0.0
    rollout_share: float = 0.2
    factored: bool = True
    robust_punishment: bool = False
    round_growth: float = 1.0

    def rollout_alpha(self, p: float, agents: int) -> float:
        """Each rollout bound's failure probability (see ``rollout_share``)."""
        return self.rollout_share * p / ((self.max_rounds + 1) * agents)

    def sets_p(self, p: float, budget: str | int) -> float:
        """The failure probability the confidence sets get: all of p unless rollouts take a share."""
        return p * (1.0 - self.rollout_share) if self.uses_rollouts(budget) else p

    def uses_rollouts(self, budget: str | int) -> bool:
        """Whether a run with this budget bounds J_j by rollouts too (only when it samples for ε̄)."""
        return self.rollouts > 0 and budget != "verify"

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of its range."""
        counts = {"base": (self.base, 2), "growth": (self.growth, 2), "max_rounds": (self.max_rounds, 1), "max_level": (self.max_level, 1),
                  "verify_rounds": (self.verify_rounds, 1), "forecasts": (self.forecasts, 1),
                  "judge_after": (self.judge_after, 0), "rollouts": (self.rollouts, 0)}
        for name, (value, least) in counts.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
                raise ValueError(f"estimation.{name} must be an integer ≥ {least}, got {value!r}")
        positive = {"budget_factor": self.budget_factor, "estimate_factor": self.estimate_factor,
                    "forecast_work": self.forecast_work, "aim": self.aim, "give_up": self.give_up,
                    "round_growth": self.round_growth}
        for name, value in positive.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 < value < math.inf:
                raise ValueError(f"estimation.{name} must be a positive number, got {value!r}")
        for name, value in {"switch_margin": self.switch_margin, "keep_gain": self.keep_gain,
                            "rollout_cost": self.rollout_cost}.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 <= value < math.inf:
                raise ValueError(f"estimation.{name} must be a number ≥ 0, got {value!r}")
        for name, flag in {"factored": self.factored, "robust_punishment": self.robust_punishment}.items():
            if not isinstance(flag, bool):
                raise ValueError(f"estimation.{name} must be True or False, got {flag!r}")  # noqa: TRY004
        share = self.rollout_share
        if isinstance(share, bool) or not isinstance(share, numbers.Real) or not 0 < share < 1:
            raise ValueError(f"estimation.rollout_share must be in (0, 1), got {share!r}")

    @property
    def levels(self) -> tuple[int, ...]:
        """The per-pair totals a pair can have, fixed before the first draw."""
        return tuple(self.base * self.growth**i for i in range(self.max_level + 1))

    @property
    def split(self) -> int:
        """Draws of a new pair that fix its cells (``markov.estimate.heldout_split`` of ``base``)."""
        from ...markov.estimate import heldout_split  # NumPy is not needed to read the settings (marl-search -h)

        return heldout_split(self.base)
