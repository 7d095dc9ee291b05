"""Planned candidates: joint policies planned on M̃ × (ℛ_1 … ℛ_n) that keep deviations unprofitable.

Path policies (§6.4) are learned cooperatively and ignore who could profit by deviating, which
is the limitation the thesis names in §6.8 (Intersection φ2: the blue car should wait in the
crossing for the cars behind it, a plan no product-graph path describes). This module is a
second source of candidates for the same verification (Alg. 6): it plans directly on the
estimated model M̃ = BFS-ESTIMATE(M) with every agent's reward-machine state, and uses the
punishment values W^j_t(s, a, q_j) of ``nash.minmax`` (independent of the candidate) to keep
every agent's deviation unprofitable while it maximizes welfare.

**The incentive constraint.** For a deterministic plan σ on nodes x = (t, s, q⃗) the punishment
game's values (``nash.punishment``) satisfy, with A^j_t(x, a) = max_{a'_j ≠ a_j} W^j_t(s, (a'_j,
a_−j), q_j) the best one-shot deviation and J^j the plan's continuation values,

    D^j_t(x) − J^j_t(x) = max( E[D^j_{t+1} − J^j_{t+1}],  A^j_t(x, σ(x)) − E[J^j_{t+1}] ),

so dev_j − Ĵ_j = sup over stopping times of E[h^j] with h^j(x) = A^j_t(x, σ(x)) − E[J^j_{t+1}].
A plan with **h^j(x) ≤ ε − δ at every node it reaches** therefore passes VERIFYNASH on M̃ for
every j: the deviator stops at most once. That is the local constraint the planner imposes.

**Promise keeping.** Plain backward induction with that constraint fails: the subtree chosen
first maximizes welfare without knowing that its parent must pay some agent a little
continuation value to deter a deviation there. So each node keeps several *options*: the
best welfare, and the best welfare subject to a promise J^j(x) ≥ w for a few levels w per
agent (the recursive approach to equilibria with promised continuation values). A parent
action's children are assigned options so that the expected promise E[J^j_{t+1}] ≥
A^j_t(x, a) − (ε − δ) holds for every j — a multiple-choice knapsack solved by single swaps
(the cheapest one child that closes every deficit) and greedy swap rounds (best deficit
reduction per welfare lost). The promise grid is a heuristic; soundness does not depend on it:
every option is a concrete plan whose constraints were checked exactly, and VERIFYNASH
decides anyway.

**Rooms.** The planner runs four passes, each a module (``plan.plan_candidates`` calls them in
order):

- ``reachability``: the node set of layer t is the (s, q⃗) reachable from (s₀, q⃗₀) in M̃ under any
  joint actions; the successors of a (node, joint action) pair are M̃'s row of (s, a) mapped into
  layer t + 1, one sparse pair → child matrix per layer, so every expectation the backup needs is
  a sparse product (no Python loop per state or action).
- ``thresholds``: A^j_t(x, a) and the thresholds θ^j_t(x, a) = A^j_t(x, a) − m on E[J^j_{t+1}].
- ``backup`` (with ``knapsack``): the options of layer t from those of layer t + 1, backward
  from t = H. A child keeps its option 0 unless the knapsack swapped it, so a chosen plan is
  stored as its joint action and its few *exceptions* (successor → option); options whose plans
  coincide are merged, which is what the policy stores.
- ``extraction``: the distinct root options as ``PlannedPolicy`` objects.

``config`` holds ``PlannerConfig`` (``SearchConfig.planner``) and ``source`` the candidate source
``PlannedCandidates``.

**Estimation error.** The plan is tuned to M̃. Two settings make it less so (``PlannerConfig``):
``smoothing`` (default) lets the objective trust less the pairs whose samples kept meeting new
outcomes (their Good–Turing unseen mass goes to the node's successors under any joint action);
``confidence`` keeps the constraints on a lower confidence bound of J against an upper one of W.
Neither touches what VERIFYNASH checks. No simulator step is taken here: the planner's only
samples are BFS-ESTIMATE's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...lazy import lazy_face

if TYPE_CHECKING:
    from .config import PlannerConfig
    from .extraction import PlannedCandidate
    from .plan import plan_candidates
    from .source import PlannedCandidates
    from .thresholds import best_deviation_values

__all__ = ["PlannedCandidate", "PlannedCandidates", "PlannerConfig", "best_deviation_values", "plan_candidates"]

__getattr__, __dir__ = lazy_face(__name__, {
    "PlannerConfig": ".config",
    "PlannedCandidate": ".extraction",
    "plan_candidates": ".plan",
    "PlannedCandidates": ".source",
    "best_deviation_values": ".thresholds",
})
