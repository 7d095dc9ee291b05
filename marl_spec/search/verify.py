"""VERIFYNASH (Alg. 6) and PUNSTRAT: accept a candidate π on M̃, then give it its punishments.

For a candidate π and every agent j, the punishment game ℳ̃_j^π (Thm. 6.8) is solved exactly
on the estimated model: Ĵ_j(π) is j's score when everybody follows π, dev_j the min-max
value when j may deviate and the others then punish it. π is accepted when

    dev_j ≤ Ĵ_j(π) + ε − δ    for every agent j,

and the accepted π becomes π ⋈ τ, τ[j] being the coalition's min-max strategy on every state
(t, s, q_j) reachable after a deviation of j (§6.5.1, Fig. 6.5).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..certificate.confidence import ConfidenceSets
from ..nash.nash_policy import NashPolicy
from ..nash.punishment import PunishmentGames, SupportGraph, deviation_values, punishment_tables, support_graph
from ..types import AgentID
from .candidates import Candidate

__all__ = ["CandidateVerdict", "verify_candidate", "verify_nash", "punishment_strategy", "nash_policy_of"]

_TOLERANCE = 1e-12
"""Slack on the acceptance test, so rounding never rejects a candidate that passes exactly."""


@dataclass(frozen=True)
class CandidateVerdict:
    """VERIFYNASH's answer for one candidate (Alg. 6).

    Attributes:
        candidate: the candidate π.
        accepted: dev_j ≤ Ĵ_j + ε − δ for every agent j.
        scores: Ĵ_j(π) per agent (agent order), exact on M̃.
        deviations: dev_j per agent, the min-max value of ℳ̃_j^π.
        support: π's run in M̃ (what PUNSTRAT starts from).
    """

    candidate: Candidate
    accepted: bool
    scores: tuple[float, ...]
    deviations: tuple[float, ...]
    support: SupportGraph

    @property
    def welfare(self) -> float:
        """(1/n) Σ_j Ĵ_j(π)."""
        return float(np.mean(self.scores))

    @property
    def memory_states(self) -> int:
        """|M|: the distinct memories of π reached in M̃ (the PAC bound of Alg. 5)."""
        return self.support.memories()

    def record(self, agents: Sequence[AgentID], rank: int) -> dict[str, Any]:
        """Plain JSON of the verdict: its place ``rank`` in the verification order, the source's
        fields, then Ĵ_j, dev_j, |M| and the decision."""
        return {
            "rank": rank,
            "source": self.candidate.source,
            **self.candidate.record,
            "welfare": self.welfare,
            "scores": dict(zip(agents, self.scores)),
            "deviations": dict(zip(agents, self.deviations)),
            "memory_states": self.memory_states,
            "accepted": self.accepted,
        }


def verify_candidate(
    candidate: Candidate, punishment: PunishmentGames, *, epsilon: float, delta: float
) -> CandidateVerdict:
    """Lines 2-6 of Alg. 6 for one candidate: Ĵ_j and dev_j for every j, and the decision.

    Args:
        candidate: π (its policy must be a ``DeterministicPolicy``).
        punishment: M̃, ℛ_j, their labels and V^⊤_j, shared by every candidate.
        epsilon, delta: ε and δ; the acceptance margin is ε − δ.
    """
    graph = support_graph(punishment.model, candidate.policy, punishment.machines, punishment.labels)
    devs, scores = deviation_values(graph, punishment.model, punishment.deviated_values)
    margin = epsilon - delta
    ok = all(d <= s + margin + _TOLERANCE for d, s in zip(devs, scores))
    return CandidateVerdict(candidate, ok, tuple(scores), tuple(devs), graph)


def verify_nash(
    candidates: Sequence[Candidate],
    punishment: PunishmentGames,
    *,
    epsilon: float,
    delta: float,
    max_candidates: int | None = None,
    on_progress: Callable[[str, int, int], None] | None = None,
    known: CandidateVerdict | None = None,
) -> list[CandidateVerdict]:
    """The verification loop of Alg. 3: verify candidates in order until one is accepted.

    ``known``: a verdict already computed on ``punishment`` with the same ε and δ (its candidate's is
    not recomputed).

    Returns:
        The verdicts in order; the last one is the accepted candidate's, if any was accepted.
        At most ``max_candidates`` candidates are verified (None: all).
    """
    verdicts: list[CandidateVerdict] = []
    if on_progress is not None:
        on_progress("verification", 0, len(candidates))
    for cand in candidates:
        if max_candidates is not None and len(verdicts) >= max_candidates:
            break
        if known is not None and known.candidate is cand:
            verdict = known
        else:
            verdict = verify_candidate(cand, punishment, epsilon=epsilon, delta=delta)
        verdicts.append(verdict)
        if on_progress is not None:
            on_progress("verification", len(verdicts), len(candidates))
        if verdict.accepted:
            break
    return verdicts


def punishment_strategy(
    verdict: CandidateVerdict, punishment: PunishmentGames, sets: ConfidenceSets | None = None
) -> NashPolicy:
    """PUNSTRAT: π ⋈ τ for an accepted verdict, τ[j] keyed by (t, snapshot, q_j) (``nash_policy_of``).

    Raises:
        ValueError: the verdict was not accepted.
    """
    if not verdict.accepted:
        raise ValueError("PUNSTRAT needs an accepted candidate; this verdict rejected it")
    return nash_policy_of(verdict, punishment, sets)


def nash_policy_of(
    verdict: CandidateVerdict, punishment: PunishmentGames, sets: ConfidenceSets | None = None
) -> NashPolicy:
    """π ⋈ τ for a verified candidate, accepted or not (PUNSTRAT's tables on its support; what
    adaptive estimation certifies while it is still refining M̃).

    With the confidence sets a certificate of the policy uses, τ[j] also covers the ⊤ states
    their composed cells lead to (``ConfidenceSets.observed``): the certificate's graph
    (``certificate.support_problem``) punishes a deviator there, so the policy must too."""
    also = None if sets is None or sets.observed is None else _composed_successors(sets)
    punishments = punishment_tables(verdict.support, punishment.model, punishment.deviated_values,
                                    punishment.model.states, also)
    return NashPolicy(verdict.candidate.policy, punishment.machines, punishments)


def _composed_successors(sets: ConfidenceSets) -> Callable[[npt.NDArray[np.int64]], tuple[Any, Any]]:
    """For rows s·|A| + a: (position in the rows, successor) of each of their composed cells."""
    composed = ~np.asarray(sets.observed, dtype=bool)

    def successors(rows: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        pos, cell = sets.cells_of(rows)
        pick = composed[cell]
        return pos[pick], sets.cells[cell[pick]]

    return successors
