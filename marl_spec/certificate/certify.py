"""ε̄: an upper confidence bound on ε_min(π) from samples alone, and its verdict.

    ε̄ = max_j ( U_j − L_j ),   L_j ≤ J_j(π),   U_j ≥ sup over j's deviations of J_j    (``robust_dp``)

holds with probability ≥ 1 − p over the estimation samples (``confidence``, (★)), for every policy
at once, so also for the one the search chose from the same samples. "PAC-certified" means
ε̄ ≤ ε: with probability ≥ 1 − p, π is an ε-Nash equilibrium of the real game.

This replaces nothing in the thesis' verification: VERIFYNASH (Alg. 6) still decides on M̃ with
the margin δ, and the δ that Thm. 6.10 certifies for K is still reported beside ε̄.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ..markov.empirical import EmpiricalGame
from ..policy import JointPolicy
from ..spectrl.reward_machine import RewardMachine
from .confidence import ConfidenceSets, confidence_sets
from .robust_dp import AgentBounds, RobustProblem, robust_bounds
from .rollout_bound import RolloutBound

__all__ = ["Certificate", "certify", "verdict_of", "exact_verdict", "with_rollout_bound", "raise_lower", "NOT_CERTIFIED", "ROLLOUT_METHOD"]


@dataclass
class Certificate:
    """ε̄ and what it is made of (JSON: ``to_json``).

    Attributes:
        epsilon_bound: ε̄ = max_j (U_j − L_j) ∈ [0, 1].
        agents: per agent, ``J_lower`` (L_j), ``deviation_upper`` (U_j) and ``gain_upper``.
        method: the confidence sets' construction.
        p: the failure probability: Pr[ε̄ < ε_min(π)] ≤ p.
        samples: the estimation samples the sets were built from.
        heldout_samples: those of them that counted cell masses.
        pairs: estimated (state, joint action) pairs.
        rollouts: fresh rollouts of π whose successes bound J_j from below as well
            (``rollout_bound``; 0: none), and ``rollout_samples`` the simulator steps they took.
    """

    epsilon_bound: float
    agents: dict[str, dict[str, float]]
    method: str
    p: float
    samples: int
    heldout_samples: int
    pairs: int
    bounds: list[AgentBounds] = field(default_factory=list, repr=False, compare=False)
    rollouts: int = 0
    rollout_samples: int = 0

    def certifies(self, epsilon: float) -> bool:
        """Whether ε̄ ≤ ε (π is then an ε-Nash equilibrium with probability ≥ 1 − p)."""
        return self.epsilon_bound <= epsilon + 1e-12

    def to_json(self) -> dict[str, Any]:
        return {
            "epsilon_bound": self.epsilon_bound, "agents": self.agents, "method": self.method, "p": self.p,
            "samples": self.samples, "heldout_samples": self.heldout_samples, "pairs": self.pairs,
            **({"rollouts": self.rollouts, "rollout_samples": self.rollout_samples} if self.rollouts else {}),
        }


def certify(
    model: EmpiricalGame, policy: JointPolicy, machines: Sequence[RewardMachine], *, p: float,
    max_pairs: int | None = None, sets: ConfidenceSets | None = None, problem: RobustProblem | None = None,
    weights: bool = True,
) -> Certificate:
    """The certificate of ``policy`` from the samples behind ``model``.

    Args:
        model: M̃ from ``bfs_estimate(..., split > 0)`` (or its adaptive refinement).
        policy: a ``JointPolicy`` for the model's agents (e.g. π ⋈ τ).
        machines: ℛ_j per agent, in the model's agent order.
        p: failure probability, 0 < p < 1.
        max_pairs: the estimation's label budget (its state budget × |A|), or None.
        sets: confidence sets already built for this model and p.
        problem: π's nodes and rows on these sets' cells, when already built.
        weights: whether the bounds carry their pair weights (``AgentBounds.pair_weight``, where to
            sample next); a certificate no sampling follows does without them, at less cost.

    Raises:
        CertificateUnavailable: the model kept no held-out draws.
    """
    sets = sets if sets is not None else confidence_sets(model, p, max_pairs=max_pairs)
    bounds = robust_bounds(model, sets, policy, machines, problem=problem, weights=weights)
    agents = {
        str(a): {"J_lower": b.on_policy, "deviation_upper": b.deviation, "gain_upper": b.gain}
        for a, b in zip(model.agents, bounds)
    }
    eps = max((b.gain for b in bounds), default=0.0)
    return Certificate(
        epsilon_bound=float(eps), agents=agents, method=sets.method, p=float(p), samples=int(model.num_samples),
        heldout_samples=int(sets.heldout.sum() if sets.heldout_total is None else sets.heldout_total), pairs=sets.num_pairs,
        bounds=bounds,
    )


def with_rollout_bound(certificate: Certificate, bound: RolloutBound) -> Certificate:
    """The certificate with L_j = max(L_j of the robust DP, L^roll_j of fresh rollouts of π).

    Both are lower bounds on J_j(π), each on its own event (the sets' (★) and the rollouts'
    Clopper-Pearson bounds); on both events their maximum is one too, and the failure
    probabilities add up (the caller splits p between them). Where the rollouts bound J_j, the
    agent's pair weights keep only the share that widens U_j (``AgentBounds.deviation_weight``).
    """
    bounds = raise_lower(certificate.bounds, bound.lower)
    agents = {
        name: {**part, "J_lower": b.on_policy, "J_lower_robust": old.on_policy, "J_lower_rollouts": roll, "gain_upper": b.gain}
        for (name, part), b, old, roll in zip(certificate.agents.items(), bounds, certificate.bounds, bound.lower)
    }
    return Certificate(
        epsilon_bound=max((b.gain for b in bounds), default=0.0), agents=agents,
        method=f"{certificate.method}; {ROLLOUT_METHOD}", p=certificate.p, samples=certificate.samples,
        heldout_samples=certificate.heldout_samples, pairs=certificate.pairs, bounds=bounds,
        rollouts=bound.rollouts, rollout_samples=bound.samples,
    )


def raise_lower(bounds: Sequence[AgentBounds], lower: Sequence[float]) -> list[AgentBounds]:
    """Each agent's bounds with L_j = max(L_j, ``lower[j]``); where ``lower[j]`` is the larger, its pair
    weights keep only the share that widens U_j (``AgentBounds.deviation_weight``)."""
    out = []
    for b, roll in zip(bounds, lower):
        weight = b.deviation_weight if roll >= b.on_policy and len(b.deviation_weight) else b.pair_weight
        out.append(AgentBounds(max(b.on_policy, float(roll)), b.deviation, weight, b.deviation_weight))
    return out


ROLLOUT_METHOD = "J_j also bounded from below by fresh rollouts of π (one-sided Clopper-Pearson), the larger bound taken"
"""How ``with_rollout_bound`` extends the confidence method, as reported in certificates."""


NOT_CERTIFIED = "not certified"
"""The start of every verdict of an accepted policy whose ε̄ does not reach ε."""


def verdict_of(certificate: Certificate | None, epsilon: float, *, accepted: bool, samples_needed: int | None = None) -> str:
    """The verdict of a search, worded by what it proves.

    - "PAC-certified": ε̄ ≤ ε (with probability ≥ 1 − p an ε-Nash equilibrium of the real game);
    - "not certified: ε̄ = … > ε = …; …": the policy passed VERIFYNASH on M̃ only, which proves
      nothing about the real game; it names what would certify it (``samples_needed``, the bound's
      own projection, ``certificate.forecast``) or, without a certificate, how to get one;
    - "no equilibrium found": no candidate passed.
    """
    if not accepted:
        return "no equilibrium found"
    if certificate is None:
        return f"{NOT_CERTIFIED}: no ε̄ computed (certify=False); passes verification on the estimated model only"
    if certificate.certifies(epsilon):
        return "PAC-certified"
    need = (
        f"the bound projects about {samples_needed / 1e6:.3g}M estimation samples to certify"
        if samples_needed is not None else "the bound cannot project the samples to certify (ε̄ = 1)"
    )
    return (
        f"{NOT_CERTIFIED}: ε̄ = {certificate.epsilon_bound:.3g} > ε = {epsilon:g}; passes verification on the "
        f"estimated model only; {need}"
    )


def exact_verdict(epsilon_min: float | None, epsilon: float, *, accepted: bool) -> str:
    """The verdict of a search on the true model (``model="exact"``), where ε_min(π ⋈ τ) is known:

    - "exact ε-Nash equilibrium (ε_min = …)": ε_min ≤ ε;
    - "not an ε-Nash equilibrium: exact ε_min = … > ε = …";
    - "no equilibrium found": no candidate passed.
    """
    if not accepted or epsilon_min is None:
        return "no equilibrium found"
    if epsilon_min <= epsilon + 1e-12:
        return f"exact ε-Nash equilibrium (ε_min = {epsilon_min:.4f})"
    return f"not an ε-Nash equilibrium: exact ε_min = {epsilon_min:.4f} > ε = {epsilon:g}"
