"""The planner as a candidate source of HIGHNASHSEARCH (``search.candidates.CandidateSource``)."""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass

from ...markov.empirical import EmpiricalGame
from ..candidates import Candidate, CandidateContext
from .config import PlannerConfig
from .plan import plan_candidates

__all__ = ["PlannedCandidates"]


class PlannedCandidates:
    """Planned candidates as a candidate source (after BFS-ESTIMATE; no simulator step of its own).

    ``config`` None is ``PlannerConfig()``; HIGHNASHSEARCH builds this source from
    ``SearchConfig.planner`` unless it is given ``sources=``.
    """

    name = "planned"
    needs_model = True
    accepted_on_model = True
    """Every plan keeps h^j ≤ ε − δ at each node it reaches, so it passes VERIFYNASH on M̃."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.seconds = 0.0
        """Wall time spent planning since this source was made (adaptive estimation plans once per
        round); a search records what it added (``planner_seconds``)."""
        self._memo: _Memo | None = None

    def candidates(self, context: CandidateContext) -> list[Candidate]:
        """The planner's plans on ``context.model``, best welfare on M̃ first (memoized per model and margin)."""
        assert context.model is not None and context.tops is not None and context.labels is not None
        margin = context.config.epsilon - context.config.delta
        if self._memo is not None and self._memo.holds(context.model, margin):
            return self._memo.candidates
        start = time.perf_counter()
        plans = plan_candidates(
            context.model, context.machines, context.tops, margin=margin, labels=context.labels, config=self.config,
            on_progress=context.sampler.report,
        )
        self.seconds += time.perf_counter() - start
        out = [
            Candidate(
                source=self.name, rank=c.rank, policy=c.policy, welfare=c.welfare, scores=c.scores,
                memory_bound=max(c.policy.num_nodes, 1),
                record={"target": c.target, "plan_nodes": c.policy.num_nodes, "planner": c.stats},
            )
            for c in plans
        ]
        self._memo = _Memo(weakref.ref(context.model), margin, out)
        return out


@dataclass(frozen=True)
class _Memo:
    """The last plans and what they were planned on: the model itself (by a weak reference, compared with
    ``is``: an ``id`` can be reused once the model is gone) and the margin ε − δ."""

    model: weakref.ref[EmpiricalGame]
    margin: float
    candidates: list[Candidate]

    def holds(self, model: EmpiricalGame, margin: float) -> bool:
        """Whether these are the plans on ``model`` with ``margin``."""
        return self.model() is model and self.margin == margin
