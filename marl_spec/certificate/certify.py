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
from ..spectrl.reward_machine import RewardMachine
from .confidence import METHOD, ConfidenceSets, confidence_sets
from .robust_dp import AgentBounds, RobustProblem, robust_bounds

__all__ = ["Certificate", "certify", "verdict_of", "NOT_CERTIFIED"]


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
    """

    epsilon_bound: float
    agents: dict[str, dict[str, float]]
    method: str
    p: float
    samples: int
    heldout_samples: int
    pairs: int
    bounds: list[AgentBounds] = field(default_factory=list, repr=False, compare=False)

    def certifies(self, epsilon: float) -> bool:
        """Whether ε̄ ≤ ε (π is then an ε-Nash equilibrium with probability ≥ 1 − p)."""
        return self.epsilon_bound <= epsilon + 1e-12

    def to_json(self) -> dict[str, Any]:
        return {
            "epsilon_bound": self.epsilon_bound, "agents": self.agents, "method": self.method, "p": self.p,
            "samples": self.samples, "heldout_samples": self.heldout_samples, "pairs": self.pairs,
        }


def certify(
    model: EmpiricalGame, policy: Any, machines: Sequence[RewardMachine], *, p: float, max_pairs: int | None = None,
    sets: ConfidenceSets | None = None, problem: RobustProblem | None = None, weights: bool = True,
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
        epsilon_bound=float(eps), agents=agents, method=METHOD, p=float(p), samples=int(model.num_samples),
        heldout_samples=int(sets.heldout.sum()), pairs=sets.num_pairs, bounds=bounds,
    )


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
