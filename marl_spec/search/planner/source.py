"""The planner as a candidate source of HIGHNASHSEARCH (``search.candidates.CandidateSource``)."""

from __future__ import annotations

import time

from ..candidates import Candidate, CandidateContext
from .config import PlannerConfig
from .plan import plan_candidates

__all__ = ["PlannedCandidates"]


class PlannedCandidates:
    """Planned candidates as a candidate source (after BFS-ESTIMATE; no simulator step of its own)."""

    name = "planned"
    needs_model = True
    accepted_on_model = True
    """Every plan keeps h^j ≤ ε − δ at each node it reaches, so it passes VERIFYNASH on M̃."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.seconds = 0.0
        """Wall time spent planning, over every call (adaptive estimation plans once per round)."""
        self._memo: tuple[int, float, list[Candidate]] | None = None

    def candidates(self, context: CandidateContext) -> list[Candidate]:
        """The planner's plans on ``context.model``, best welfare on M̃ first (memoized per model)."""
        assert context.model is not None and context.tops is not None and context.labels is not None
        margin = context.config.epsilon - context.config.delta
        if self._memo is not None and self._memo[0] == id(context.model) and self._memo[1] == margin:
            return self._memo[2]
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
        self._memo = (id(context.model), margin, out)
        return out
