"""Candidates of HIGHNASHSEARCH (Alg. 3) and the seam through which their sources plug in.

A *candidate source* proposes deterministic finite-state joint policies π for VERIFYNASH
(Alg. 6). PRIORITIZEDENUMERATION (Alg. 4, ``prioritized_enumeration.PathCandidates``) is one:
it learns path policies π_ρ before BFS-ESTIMATE. A source that needs the estimated model
declares ``needs_model = True`` and runs after BFS-ESTIMATE, when the context also carries M̃,
the state labels and the deviated-game values V^⊤ of every agent (``nash.minmax.PunisherValues``).

Every source returns its candidates best welfare estimate first; ``merge_candidates`` orders
the union by that estimate (ties: source order, then the source's rank), and the verification
loop takes them in that order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..graph.abstract import AbstractGraph
from ..markov.empirical import EmpiricalGame
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.minmax import PunisherValues
from ..nash.punishment import PunishmentGames
from ..policy import DeterministicPolicy
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine
from ..types import AgentID
from .config import SearchConfig

__all__ = ["Candidate", "CandidateContext", "CandidateSource", "merge_candidates"]


@dataclass(frozen=True)
class Candidate:
    """One policy proposed for VERIFYNASH.

    Attributes:
        source: the name of the source that proposed it (``"path"`` for Alg. 4).
        rank: its position in the source's own list (0 = the source's best).
        policy: π, any ``DeterministicPolicy`` (what ``nash.punishment.support_graph`` runs).
        welfare: the source's estimate of (1/n) Σ_i J_i(π), the key the candidates are ordered by.
        scores: the source's estimate of J_i(π) per agent.
        memory_bound: an upper bound on π's memory size |M| (the PAC sample size of Alg. 5, line 2).
        record: source-specific fields copied into the verification record (plain JSON; for a
            path policy: ``active``, ``path``, ``welfare_mc``, ``scores_mc``, ``edge_success``).
    """

    source: str
    rank: int
    policy: DeterministicPolicy
    welfare: float
    scores: Mapping[AgentID, float]
    memory_bound: int = 1
    record: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CandidateContext:
    """What a candidate source may read. Before BFS-ESTIMATE the model fields are None.

    Attributes:
        sampler: the run's counting sampler (its phase labels the steps a source takes).
        rng: the run's one generator (a source's draws change every later draw: keep their order).
        agents: the agents in the game's order (the order of ``machines``, ``labels`` and
            ``deviated_values``).
        specs, graphs: φ_i and its abstract graph 𝒢_i per agent.
        machines: ℛ_i per agent, in ``agents`` order.
        horizon: H.
        config: the run's settings.
        default_action: the joint-action index played where a learned policy knows nothing.
        on_progress: the run's progress callback (phase, done, total), or None.
        punishment: M̃, the labels and V^⊤ of every agent (``needs_model`` sources only; also
            readable as ``model``, ``labels`` and ``deviated_values``), what VERIFYNASH will check
            against.
        solver: the run's zero-sum stage-game solver (shared, so its counters cover every LP).
    """

    sampler: Sampler
    rng: np.random.Generator
    agents: tuple[AgentID, ...]
    specs: Mapping[AgentID, Spec]
    graphs: Mapping[AgentID, AbstractGraph]
    machines: tuple[RewardMachine, ...]
    horizon: int
    config: SearchConfig
    default_action: int = 0
    on_progress: Callable[[str, int, int], None] | None = None
    punishment: PunishmentGames | None = None
    solver: ZeroSumSolver | None = None

    @property
    def model(self) -> EmpiricalGame | None:
        """M̃ from BFS-ESTIMATE (None before it)."""
        return None if self.punishment is None else self.punishment.model

    @property
    def labels(self) -> tuple[np.ndarray, ...] | None:
        """Per agent, ℛ_i's label of every state of M̃ (None before BFS-ESTIMATE)."""
        return None if self.punishment is None else self.punishment.labels

    @property
    def deviated_values(self) -> tuple[PunisherValues, ...] | None:
        """Per agent j, V^⊤ and the coalition's min-max strategies on M̃ × ℛ_j (None before BFS-ESTIMATE)."""
        return None if self.punishment is None else self.punishment.deviated_values

    @property
    def tops(self) -> tuple[PunisherValues, ...] | None:
        """The same as ``deviated_values`` (V^⊤, "V top"), under its short name."""
        return self.deviated_values


@runtime_checkable
class CandidateSource(Protocol):
    """A pluggable producer of candidates for HIGHNASHSEARCH.

    A class that subclasses ``CandidateSource`` explicitly inherits the defaults of
    ``accepted_on_model`` (False) and ``seconds`` (0.0); any other class declares all five members.

    Attributes:
        name: written into each candidate's ``source`` and verification record.
        needs_model: False — runs before BFS-ESTIMATE (``context.model`` is None); True — runs
            after it, with ``punishment`` (``model``, ``labels``, ``deviated_values``) and ``solver`` set.
        accepted_on_model: True when every candidate the source returns passes VERIFYNASH on the
            model it was built from (the planner's plans do by construction); the driver then
            checks that every source runs on M̃.
        seconds: wall time the source has spent on its own computation (not counted by the
            sampler's phases), counting on over every search it is given to; the driver records
            what the sources added during the search as ``planner_seconds``.
    """

    name: str
    needs_model: bool
    accepted_on_model: bool = False
    seconds: float = 0.0

    def candidates(self, context: CandidateContext) -> list[Candidate]:
        """The source's candidates, best welfare estimate first, ``rank`` 0, 1, …"""
        ...


def merge_candidates(lists: Sequence[Sequence[Candidate]]) -> list[Candidate]:
    """One verification order for candidates from several sources: welfare estimate descending;
    ties go to the earlier source, then to the source's rank (a single list keeps its order)."""
    keyed = [(-c.welfare, s, c.rank, c) for s, cands in enumerate(lists) for c in cands]
    keyed.sort(key=lambda x: x[:3])
    return [c for *_, c in keyed]
