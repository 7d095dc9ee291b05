"""Adaptive BFS-ESTIMATE: sample more where the verification of the current candidate needs it.

Alg. 5 spends the same K on every (state, joint action). Most pairs hardly matter for a given
candidate π ⋈ τ: the values VERIFYNASH compares (Ĵ_j and dev_j) depend on a pair (s, a) in
proportion to how often π's run, or a deviator's best response against τ, plays a at s. The
simulation lemma makes this precise to first order: for a value function V with range [0, 1],

    |V̂ − V| ≤ Σ_t Σ_{s,a} d_t(s, a) · |(P̃(s, a, ·) − P(s, a, ·)) · V_{t+1}|,

with d the occupancy measure of the process whose value V is. So the rule here is:

1. BFS-ESTIMATE with ``base`` samples per pair (every state, every joint action).
2. Propose the best candidate on M̃ and compute the occupancy weights d(s, a) of π's run, of every
   one-step deviation from it (weight: the occupancy of the node it leaves, so a deviation that
   looks worthless on M̃ is looked at too), and of each agent's best response against τ in the
   punished phase.
3. With n(s, a) samples a pair's contribution is at most d(s, a) · w(s, a), w = sqrt(ln(2 / p_r) / (2 n))
   (Hoeffding for a fixed V in [0, 1]; p_r = p / (|S̃| |A| 2^{r+1}) in round r, so repeated looks are
   paid for). Stop when Σ d · w ≤ δ / 2 for π's run and for every deviator (the gains are then within
   δ of their estimates: the precision the thesis gives δ).
4. Otherwise multiply n by ``growth`` on the pairs with the largest d · w, within this round's share of
   the budget (``budget_factor`` × the first BFS-ESTIMATE's samples), and go to 2.

With Hoeffding widths the stopping test of step 3 is rarely met on the built-in games (their sums run
over H steps), so in practice the budget ends the rounds; the rule's value is *where* it puts the
samples. It is a sizing rule, not a certificate (V is chosen from the same samples). It is the same
rule for every game: no per-scenario K.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import StateBudgetExceeded
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate
from ..markov.sampler import Sampler
from ..nash.matrix_game import ZeroSumSolver
from ..nash.minmax import PunisherValues
from ..nash.punishment import PunishmentGames, SupportGraph, support_graph, unilateral_deviations
from ..policy import DeterministicPolicy
from ..spectrl.reward_machine import RewardMachine

__all__ = ["AdaptiveRule", "RoundReport", "estimate_adaptively", "occupancy_weights", "error_estimate", "refine"]


@dataclass(frozen=True)
class AdaptiveRule:
    """The adaptive estimation rule (one rule for every game).

    Attributes:
        base: samples per (state, joint action) of the first BFS-ESTIMATE.
        budget_factor: the total may grow to this multiple of the first BFS-ESTIMATE's samples.
        growth: a refined pair's sample count is multiplied by this factor.
        max_rounds: refinement rounds at most.
    """

    base: int = 50
    budget_factor: float = 4.0
    growth: int = 4
    max_rounds: int = 2


@dataclass
class RoundReport:
    """What one adaptive round saw and did."""

    round: int
    samples: int
    error: float
    pairs_refined: int = 0
    extra_samples: int = 0
    per_agent: list[float] = field(default_factory=list)


def _strides(sizes: Sequence[int]) -> list[int]:
    return [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]


def occupancy_weights(
    graph: SupportGraph, model: EmpiricalGame, tops: Sequence[PunisherValues]
) -> tuple[npt.NDArray[np.float64], list[npt.NDArray[np.float64]]]:
    """Occupancy weights d(s, a) (summed over t) of π's run and, per agent j, of its deviations.

    Returns ``(d_pi, [d_j])``, arrays of shape (|S̃|, |A|). ``d_j`` holds every one-step deviation
    of j from π (weighted by the occupancy of the node it leaves) and j's best response against
    τ_j in the punished phase after it: after the deviation that is optimal on M̃ (its stopping
    rule from the punishment game) and after every other one (weighted by the occupancy of the node
    it leaves), since the deviation that pays in the real game need not be the one M̃ favours.
    """
    horizon = model.horizon
    num_s, num_a = model.num_states, model.num_joint_actions
    sizes = model.action_sizes
    strides = _strides(sizes)
    mat = model.matrix
    d_pi = np.zeros((num_s, num_a))
    mu: list[npt.NDArray[np.float64]] = [np.ones(1)]
    for t in range(horizon):
        layer = graph.layers[t]
        nxt = np.zeros(len(graph.layers[t + 1]))
        for i, (s, _, _) in enumerate(layer):
            a = graph.actions[t][i]
            d_pi[s, a] += mu[t][i]
            ids, probs = graph.succ[t][i]
            np.add.at(nxt, ids, mu[t][i] * probs)
        mu.append(nxt)
    out: list[npt.NDArray[np.float64]] = []
    for j, top in enumerate(tops):
        stride, n_j = strides[j], sizes[j]
        d_j = np.zeros((num_s, num_a))
        # the deviator's values on the support graph: follow (D of the next layer) vs deviate now
        last = graph.layers[horizon]
        dv = np.array([top.reward[s, qs[j]] for s, _, qs in last], dtype=np.float64)
        stop: list[npt.NDArray[np.int64]] = [np.zeros(0, dtype=np.int64)] * horizon
        for t in range(horizon - 1, -1, -1):
            layer = graph.layers[t]
            new = np.empty(len(layer))
            choice = np.full(len(layer), -1, dtype=np.int64)
            for i, (s, _, qs) in enumerate(layer):
                ids, probs = graph.succ[t][i]
                follow = float(probs @ dv[ids])
                a = graph.actions[t][i]
                own = (a // stride) % n_j
                base = a - own * stride
                best, arg = follow, -1
                for alt in range(n_j):
                    if alt != own:
                        v = float(top.after[t, s, base + alt * stride, qs[j]])
                        if v > best + 1e-12:
                            best, arg = v, base + alt * stride
                new[i] = top.reward[s, qs[j]] + best
                choice[i] = arg
            dv = new
            stop[t] = choice
        # forward: not-yet-deviated mass, deviations, then the punished phase on (s, q_j)
        num_q = top.values.shape[2]
        nu = np.zeros((num_s, num_q))
        alive = np.ones(1)
        for t in range(horizon):
            layer = graph.layers[t]
            nxt_alive = np.zeros(len(graph.layers[t + 1]))
            nu_next = np.zeros((num_s, num_q))
            for i, (s, _, qs) in enumerate(layer):
                m = mu[t][i]
                q2 = int(top.next_q[qs[j], s])
                for a_alt in unilateral_deviations(graph.actions[t][i], stride, n_j):
                    d_j[s, a_alt] += m
                    if a_alt != stop[t][i]:  # the punished phase after any deviation from π's run
                        lo, hi = mat.indptr[s * num_a + a_alt], mat.indptr[s * num_a + a_alt + 1]
                        np.add.at(nu_next[:, q2], mat.indices[lo:hi], m * mat.data[lo:hi])
                w = alive[i]
                if w <= 0.0:
                    continue
                if stop[t][i] >= 0:
                    a_dev = int(stop[t][i])
                    lo, hi = mat.indptr[s * num_a + a_dev], mat.indptr[s * num_a + a_dev + 1]
                    np.add.at(nu_next[:, q2], mat.indices[lo:hi], w * mat.data[lo:hi])
                else:
                    ids, probs = graph.succ[t][i]
                    np.add.at(nxt_alive, ids, w * probs)
            # the punished phase: the deviator's best action against τ_j at (t, s, q)
            for s, q in zip(*np.nonzero(nu > 0)):
                w = nu[s, q]
                dist = top.strategy(t, int(s), int(q))
                others = [k for k in range(len(sizes)) if k != j]
                best_v, best_a = -1.0, 0
                for alt in range(n_j):
                    v = 0.0
                    for coalition, pc in dist.items():
                        joint = sum(c * strides[k] for k, c in zip(others, coalition)) + alt * stride
                        v += pc * float(top.after[t, s, joint, q])
                    if v > best_v + 1e-12:
                        best_v, best_a = v, alt
                q2 = int(top.next_q[q, s])
                for coalition, pc in dist.items():
                    joint = sum(c * strides[k] for k, c in zip(others, coalition)) + best_a * stride
                    d_j[s, joint] += w * pc
                    lo, hi = mat.indptr[s * num_a + joint], mat.indptr[s * num_a + joint + 1]
                    np.add.at(nu_next[:, q2], mat.indices[lo:hi], w * pc * mat.data[lo:hi])
            nu, alive = nu_next, nxt_alive
        out.append(d_j)
    return d_pi, out


def pair_counts(model: EmpiricalGame) -> npt.NDArray[np.float64]:
    """n(s, a): samples behind each pair's estimate, shape (|S̃|, |A|)."""
    return np.array([[float(c.sum()) for c in row] for row in model.counts])


def widths(counts: npt.NDArray[np.float64], p_round: float) -> npt.NDArray[np.float64]:
    """Hoeffding half-widths sqrt(ln(2 / p_r) / (2 n)) of a value in [0, 1] per pair."""
    return np.sqrt(math.log(2.0 / p_round) / (2.0 * np.maximum(counts, 1.0)))


def error_estimate(weights: Sequence[npt.NDArray[np.float64]], width: npt.NDArray[np.float64]) -> list[float]:
    """Σ_{s,a} d(s, a) · w(s, a) for each occupancy weight array."""
    return [float((d * width).sum()) for d in weights]


def choose_top_ups(
    weights: Sequence[npt.NDArray[np.float64]], counts: npt.NDArray[np.float64], width: npt.NDArray[np.float64],
    *, growth: int, room: float,
) -> dict[tuple[int, int], int]:
    """Extra samples per pair: largest max_k d_k · w first, each pair's count × ``growth``, within ``room``."""
    score = np.max(np.stack(list(weights)), axis=0) * width
    order = np.argsort(-score, axis=None, kind="stable")
    num_a = counts.shape[1]
    out: dict[tuple[int, int], int] = {}
    used = 0
    for f in order.tolist():
        if score.flat[f] <= 0:
            break
        s, a = divmod(f, num_a)
        extra = int(counts[s, a] * (growth - 1))
        if used + extra > room:
            break
        out[(s, a)] = extra
        used += extra
    return out


def refine(
    sampler: Sampler, model: EmpiricalGame, extra: dict[tuple[int, int], int], *, base: int, max_states: int
) -> EmpiricalGame:
    """M̃ with ``extra[(s, a)]`` more samples of each pair (new states get ``base`` per action, BFS)."""
    states = list(model.states)
    index = dict(model.index)
    nxt_rows = [list(r) for r in model.next_states]
    cnt_rows = [list(r) for r in model.counts]
    joint = list(sampler.joint_actions)
    start = sampler.steps

    def merge(s: int, a: int, observed: dict[object, int], queue: deque[int]) -> None:
        acc: dict[int, int] = {int(k): int(v) for k, v in zip(nxt_rows[s][a].tolist(), cnt_rows[s][a].tolist())}
        for succ, c in observed.items():
            t = index.get(succ)
            if t is None:
                if len(states) >= max_states:
                    raise StateBudgetExceeded(f"adaptive BFS-ESTIMATE discovered more than max_states={max_states} states")
                t = len(states)
                index[succ] = t
                states.append(succ)
                nxt_rows.append([])
                cnt_rows.append([])
                queue.append(t)
            acc[t] = acc.get(t, 0) + int(c)
        keys = sorted(acc)
        nxt_rows[s][a] = np.array(keys, dtype=np.int64)
        cnt_rows[s][a] = np.array([acc[k] for k in keys], dtype=np.int64)

    queue: deque[int] = deque()
    for (s, a), n in sorted(extra.items()):
        if n > 0:
            merge(s, a, sampler.sample_counts(states[s], joint[a], n), queue)
    while queue:
        s = queue.popleft()
        nxt_rows[s] = [np.zeros(0, dtype=np.int64)] * len(joint)
        cnt_rows[s] = [np.zeros(0, dtype=np.int64)] * len(joint)
        for a, ja in enumerate(joint):
            merge(s, a, sampler.sample_counts(states[s], ja, base), queue)
    return EmpiricalGame(
        agents=list(model.agents), action_sizes=model.action_sizes, joint_actions=list(model.joint_actions),
        states=states, horizon=model.horizon, samples_per_pair=model.samples_per_pair,
        next_states=nxt_rows, counts=cnt_rows, num_samples=model.num_samples + sampler.steps - start, index=index,
    )


def estimate_adaptively(
    sampler: Sampler,
    machines: Sequence[RewardMachine],
    propose: Callable[[PunishmentGames], DeterministicPolicy | None],
    *,
    horizon: int,
    delta: float,
    p: float,
    max_states: int,
    solver: ZeroSumSolver,
    rule: AdaptiveRule | None = None,
) -> tuple[PunishmentGames, list[RoundReport]]:
    """BFS-ESTIMATE with ``rule.base`` per pair, then refinement rounds sized for ``propose``'s candidate.

    Args:
        sampler: the run's counting sampler (every step is counted under the phase "estimation").
        machines: ℛ_j per agent.
        propose: the candidate to size the estimate for, given the punishment games on the current M̃
            (None: stop refining).
        horizon, delta, p, max_states: H, δ, p and BFS-ESTIMATE's state budget.
        solver: the run's zero-sum solver.
        rule: the adaptive rule.

    Returns:
        The punishment games on the final M̃ and one report per round.
    """
    rule = rule or AdaptiveRule()
    start = sampler.steps
    with sampler.phase("estimation"):
        model = bfs_estimate(sampler, samples_per_pair=rule.base, horizon=horizon, max_states=max_states)
    budget = rule.budget_factor * (sampler.steps - start)
    reports: list[RoundReport] = []
    games = PunishmentGames.solve(model, machines, solver, sampler.report)
    for r in range(rule.max_rounds + 1):
        sampler.report("adaptive estimation", r, rule.max_rounds + 1)
        policy = propose(games)
        if policy is None:
            break
        graph = support_graph(model, policy, games.machines, games.labels)
        d_pi, d_js = occupancy_weights(graph, model, games.tops)
        counts = pair_counts(model)
        width = widths(counts, p / (model.num_states * model.num_joint_actions * 2 ** (r + 1)))
        errs = error_estimate([d_pi, *d_js], width)
        report = RoundReport(r, sampler.steps - start, max(errs[0] + e for e in errs[1:]), per_agent=errs[1:])
        reports.append(report)
        if report.error <= delta / 2 or r == rule.max_rounds:
            break
        room = (start + budget - sampler.steps) / (rule.max_rounds - r)
        top = choose_top_ups([d_pi, *d_js], counts, width, growth=rule.growth, room=room)
        if not top:
            break
        report.pairs_refined, report.extra_samples = len(top), int(sum(top.values()))
        with sampler.phase("estimation"):
            model = refine(sampler, model, top, base=rule.base, max_states=max_states)
        games = PunishmentGames.solve(model, machines, solver, sampler.report)
    sampler.report("adaptive estimation", len(reports), len(reports))
    return games, reports


def report_json(reports: Sequence[RoundReport]) -> list[dict[str, Any]]:
    """The rounds as plain JSON."""
    return [asdict(r) for r in reports]
