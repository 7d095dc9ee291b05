"""Where a round of adaptive estimation draws its samples: pairs of M̃ and their new totals.

Both rules take greedy steps ×``growth`` of a pair's total (``greedy_steps``), by the expected drop
of a score per sample, within the round's room; they differ in the score:

- ``plan_refinements`` (sampling for ε̄, the default ``sample_budget="certify"``): the pairs'
  first-order share of ε̄ (``AgentBounds.pair_weight``: occupancy × the gap between the robust and
  the point expectation, over the agents whose bound exceeds ε), re-forecast after each chunk;
- ``verification_refinements`` (``sample_budget="verify"``): the occupancy of π's run and of its
  deviations × the width of each pair's confidence set, so that the point estimates are good
  wherever a deviation could pay in the real game.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from ...certificate.certify import Certificate, raise_lower
from ...certificate.confidence import ConfidenceSets, projected_sets
from ...certificate.occupancy import Occupancy
from ...certificate.robust_dp import RobustProblem, robust_bounds
from ...markov.empirical import EmpiricalGame
from ...policy import JointPolicy
from ...spectrl.reward_machine import RewardMachine
from .rule import AdaptiveRule

__all__ = ["pair_totals", "greedy_steps", "verification_refinements", "plan_refinements"]


def pair_totals(model: EmpiricalGame) -> npt.NDArray[np.int64]:
    """Draws so far per pair s·|A| + a of M̃ (cell-fixing and held-out together)."""
    return np.array([int(c.sum()) for row in model.counts for c in row], dtype=np.int64)


def greedy_steps(
    score: npt.NDArray[np.float64], n_now: npt.NDArray[np.int64], *, top: int, growth: int, room: float,
    max_steps: int | None = None, shrink: float | None = None,
) -> dict[int, int]:
    """New totals per pair within ``room`` samples: greedily the step ×``growth`` with the largest
    expected drop of the score per sample (a step is taken to cut the pair's score by the factor
    ``shrink``, default ``growth``), a pair possibly several levels at once, never beyond ``top``;
    at most ``max_steps`` steps. A pair whose score is ≤ 1e-12 takes none."""
    cut = float(growth if shrink is None else shrink)
    heap = [(-sc * (1 - 1 / cut) / (n * (growth - 1)), f, float(sc), int(n))
            for f, (sc, n) in enumerate(zip(score.tolist(), n_now.tolist())) if sc > 1e-12 and n < top]
    heapq.heapify(heap)
    target: dict[int, int] = {}
    used = 0
    while heap and (max_steps is None or len(target) < max_steps):
        _, f, sc, n = heapq.heappop(heap)
        cost = n * (growth - 1)
        if used + cost > room:
            continue
        used += cost
        target[f] = n * growth
        if n * growth < top:
            sc /= cut
            heapq.heappush(heap, (-sc * (1 - 1 / cut) / (n * growth * (growth - 1)), f, sc, n * growth))
    return target


def verification_refinements(
    occupancy: Occupancy, sets: ConfidenceSets, model: EmpiricalGame, *, rule: AdaptiveRule, room: float,
) -> dict[tuple[int, int], int]:
    """Extra samples per pair for one round of ``sample_budget="verify"``, within ``room``.

    The simulation lemma bounds the error of a value on M̃ by Σ d(s, a) · ‖P̃(s, a, ·) − P(s, a, ·)‖₁
    over the occupancy d of the process it is the value of; so a pair's score is its occupancy in
    the verified processes (``certificate.occupancy``: π's run and a mixture of every agent's
    deviations) × the width of its confidence set (Σ over its cells, the rest cell included, of
    u − l: what it does not know, unseen successors among it). Greedy steps ×growth by score per
    sample, a step taken to cut the width by √growth. Spread over every pair the verified values
    depend on, not only where the certificate is loosest.
    """
    num_a = model.num_joint_actions
    counts = pair_totals(model)
    d_run, d_dev = occupancy
    score = (d_run + np.sum(d_dev, axis=0)) * sets.widths()
    step = greedy_steps(score, counts, top=max(rule.levels), growth=rule.growth, room=room,
                        shrink=math.sqrt(rule.growth))
    return {divmod(f, num_a): int(n - counts[f]) for f, n in step.items()}


def plan_refinements(
    problem: RobustProblem, sets: ConfidenceSets, model: EmpiricalGame, policy: JointPolicy,
    machines: Sequence[RewardMachine], certificate: Certificate, epsilon: float, *, rule: AdaptiveRule, room: float,
    forecast_last: bool = True, floors: Sequence[float] | None = None,
    project: Callable[[dict[int, int]], ConfidenceSets] | None = None,
) -> tuple[dict[tuple[int, int], int], float]:
    """Extra samples per pair for one round, within ``room``, and the forecast ε̄ after them.

    The round's room is spent in up to ``rule.forecasts`` chunks (fewer where a forecast costs more
    than ``rule.forecast_work`` allows). Each chunk goes to the pairs with the
    largest share of ε̄ per sample (``AgentBounds.pair_weight`` summed over the agents whose bound
    exceeds ε), and ε̄ is then *forecast* on ``projected_sets`` (the chosen pairs with their
    frequencies and more draws) so that the next chunk sees the deviation that would bind next, not
    the one already paid for. Planning stops once the forecast is ≤ ``rule.aim`` · ε. Forecasts
    only choose pairs; the certificate is always recomputed from what was actually drawn. With
    ``forecast_last=False`` the forecast after the last chunk (a whole robust DP, needed only for
    the returned figure) is skipped, and the figure returned is the one before that chunk.
    ``floors`` (per agent, a lower bound on J_j from elsewhere: rollouts) raise the forecast L_j as
    they raise the certificate's (``raise_lower``). ``project`` gives the sets as they would be with
    ``totals`` draws per pair (default: ``projected_sets``; factored sets re-pool their streams).
    """
    num_a = model.num_joint_actions
    counts = pair_totals(model)
    top = max(rule.levels)
    totals: dict[int, int] = {}
    used = 0.0
    bounds = certificate.bounds
    forecast = certificate.epsilon_bound
    work = problem.entries * sum(m.num_states for m in machines)
    chunks = max(1, min(rule.forecasts, int(rule.forecast_work * room / max(work, 1))))
    for it in range(chunks + 1):
        if it == chunks and not forecast_last:
            break
        if it > 0:
            forecast_sets = project(totals) if project is not None else projected_sets(sets, model, totals)
            bounds = robust_bounds(model, forecast_sets, policy, machines, problem=problem)
            if floors is not None:
                bounds = raise_lower(bounds, floors)
            forecast = max(b.gain for b in bounds)
        if forecast <= rule.aim * epsilon or it == chunks:
            break
        loose = [b for b in bounds if b.gain > rule.aim * epsilon]
        score = np.sum([b.pair_weight for b in loose], axis=0)
        n_now = counts.copy()
        for f, n in totals.items():
            n_now[f] = n
        step = greedy_steps(score, n_now, top=top, growth=rule.growth, room=(room - used) / (chunks - it))
        if not step:  # no step fits a chunk: the best one that fits what is left of the round
            step = greedy_steps(score, n_now, top=top, growth=rule.growth, room=room - used, max_steps=1)
        if not step:
            break
        for f, n in step.items():
            used += n - n_now[f]
            totals[f] = n
    return {divmod(f, num_a): int(n - counts[f]) for f, n in totals.items()}, float(forecast)
