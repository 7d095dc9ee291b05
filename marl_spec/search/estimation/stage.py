"""The estimation stage of HIGHNASHSEARCH (Alg. 3, line 3): M̃ and its punishment games, behind one protocol.

An ``Estimator`` turns the run's context into an ``Estimate``: the punishment games on M̃
(min-max value iteration on M̃ × ℛ_j for every agent j) and what the stage learned on the way. By
default (planned candidates) that is adaptive estimation (``adaptive``: BFS-ESTIMATE with 50
draws per pair, then rounds that sample where the best candidate's ε̄ is loosest); the
reproduction's is one BFS-ESTIMATE with a fixed K (``fixed``), the thesis' K of Alg. 5, line 2
is ``pac``, and ``exact`` reads the true model. ``estimator_of`` (``choice``) picks one from a
``SearchConfig``.

An estimator may ask ``propose`` for the best candidate on a model (adaptive estimation refines
for it); its ``memory_states`` is |M| of the candidates known before the model (Alg. 5, line 2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

from ...certificate.certify import Certificate
from ...certificate.confidence import ConfidenceSets
from ...markov.empirical import EmpiricalGame
from ...nash.nash_policy import NashPolicy
from ...nash.punishment import PunishmentGames
from ..candidates import Candidate, CandidateContext
from ..verify import CandidateVerdict

__all__ = ["Estimate", "Estimator", "Proposer", "RoundReport", "solve_punishment"]


@dataclass
class RoundReport:
    """What one round of adaptive estimation saw and did."""

    round: int
    samples: int
    epsilon_bound: float | None
    accepted: bool
    welfare: float = 0.0
    new_candidate: bool = True
    forecast: float | None = None
    pairs_refined: int = 0
    extra_samples: int = 0
    per_agent: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Estimate:
    """What the estimation stage hands to the rest of the search.

    Attributes:
        punishment: the punishment games on the final M̃ (``punishment.model`` is M̃).
        samples_per_pair: K of the result record: the fixed or PAC K, adaptive estimation's first
            ``base``, 0 for the true model.
        rounds: adaptive estimation's rounds (empty for one BFS-ESTIMATE).
        incumbent: the candidate the last round certified (or tried to): verified first on the final M̃.
        certificate: its certificate on the final M̃ (None if no round ended on it).
        verdict: its verdict on the final M̃ (None if it was verified on an earlier one only).
        sets_of: how the rounds built a model's confidence sets (per pair, or pooled per factor; at the
            share of p the rollouts left): a certificate of another candidate on M̃ uses the same;
            None: ``certificate.confidence.confidence_sets`` at p.
        warnings: what the stage could not do as asked (a numeric budget below the first BFS-ESTIMATE).
        policy: π ⋈ τ that ``certificate`` is of (τ the robust punishment with
            ``AdaptiveRule.robust_punishment``).
    """

    punishment: PunishmentGames
    samples_per_pair: int
    rounds: tuple[RoundReport, ...] = ()
    incumbent: Candidate | None = None
    certificate: Certificate | None = None
    verdict: CandidateVerdict | None = None
    sets_of: Callable[[EmpiricalGame], ConfidenceSets] | None = None
    warnings: tuple[str, ...] = ()
    policy: NashPolicy | None = None

    @property
    def model(self) -> EmpiricalGame:
        """M̃ (the true model M for ``model="exact"``)."""
        return self.punishment.model

    def rounds_json(self) -> list[dict[str, Any]]:
        """The rounds as plain JSON (the record's ``stats["adaptive_estimation"]``)."""
        return [asdict(r) for r in self.rounds]


class Proposer(Protocol):
    """The candidates an estimator may ask for."""

    @property
    def memory_states(self) -> int:
        """|M|: the largest memory bound of the candidates known before the model (1 if none)."""
        ...

    def __call__(self, punishment: PunishmentGames) -> Candidate | None:
        """The best candidate given the punishment games on a model (None: there is none)."""
        ...


@runtime_checkable
class Estimator(Protocol):
    """A way to obtain M̃ and its punishment games (Alg. 5 and its variants)."""

    def estimate(self, context: CandidateContext, propose: Proposer) -> Estimate:
        """M̃ from ``context.sampler`` (its steps counted under the phase "estimation"), and its
        punishment games solved with ``context.solver``."""
        ...


def solve_punishment(context: CandidateContext, model: EmpiricalGame) -> PunishmentGames:
    """The punishment games on ``model`` for the run's reward machines, with the run's solver.

    Raises:
        ValueError: the context has no solver (the driver sets one before the estimation stage).
    """
    if context.solver is None:
        raise ValueError("the estimation stage needs the run's zero-sum solver: set CandidateContext.solver")
    return PunishmentGames.solve(model, context.machines, context.solver, context.sampler.report)
