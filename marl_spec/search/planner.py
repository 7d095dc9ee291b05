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

**Layout.** The node set of layer t is the (s, q⃗) reachable from (s₀, q⃗₀) in M̃ under any joint
actions. Every successor of a node x shares the machine states q⃗' = δ(q⃗, L(s)), so the
successors of a (node, joint action) pair are M̃'s row of (s, a) mapped into layer t + 1: one
sparse pair → child matrix per layer, and every expectation the backup needs is a sparse product
(no Python loop per state or action). A child keeps its option 0 unless the knapsack swapped it,
so a chosen plan is stored as its joint action and its few *exceptions* (successor → option);
options whose plans coincide are merged (``_canonical``), which is what the policy stores.

**Estimation error.** The plan is tuned to M̃. Two settings make it less so (``PlannerConfig``):
``smoothing`` (default) lets the objective trust less the pairs whose samples kept meeting new
outcomes (their Good–Turing unseen mass goes to the node's successors under any joint action);
``confidence`` keeps the constraints on a lower confidence bound of J against an upper one of W.
Neither touches what VERIFYNASH checks. No simulator step is taken here: the planner's only
samples are BFS-ESTIMATE's.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ..arrays import ranges
from ..markov.empirical import EmpiricalGame
from ..nash.minmax import PunisherValues
from ..spectrl.reward_machine import RewardMachine
from ..types import AgentID, ProgressCallback
from .candidates import Candidate, CandidateContext
from .planned_policy import PlannedPolicy, PlanTables

__all__ = ["PlannedCandidate", "PlannedCandidates", "PlannerConfig", "plan_candidates", "best_deviation_values"]

_TOL = 1e-9
_MAX_CODE = 2**62


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the promise-keeping planner.

    Attributes:
        levels: promise levels w of the options "best welfare with J^j ≥ w", kept for every agent
            whose incentive constraint can bind (A^j − margin > 0 at some reachable node).
        swap_rounds: greedy swap rounds per (node, action) when one swap does not close the deficits.
        max_candidates: how many distinct root options to return as candidates.
        margin_fraction: where the planner keeps its constraints with the values on M̃ as estimated
            (no pessimism, or where no plan keeps the pessimistic ones) it keeps h^j ≤ margin_fraction
            · (ε − δ) (VERIFYNASH still accepts up to ε − δ): what is left over absorbs the estimation
            error of M̃. The pessimistic constraints use the whole ε − δ: their confidence bound is
            the buffer.
        discount: the welfare objective (not the constraints) discounts each step by this factor.
            A tie-breaker: among plans of (nearly) equal welfare on M̃ it prefers those finishing
            sooner. A plan that waits because M̃ happens to show a move as certain (all K samples
            succeeded) loses in the real game, where the move can still fail.
        confidence: β > 0 keeps the incentive constraints and the promises *with confidence*: on a
            lower bound Ĵ of the continuation values (every one-step expectation E_P̃[J] it is built
            from lowered by β standard errors sqrt(Var_P̃(J) / n(s, a)), n(s, a) the pair's samples,
            and smoothed as below) against an upper bound of the deviation values (each W^j raised
            by β standard errors), with the whole ε − δ. Where no plan keeps them, the node keeps
            the constraints on M̃ as estimated (``margin_fraction``). 0: always on M̃ as estimated.
        smoothing: whether the objective moves each pair's Good–Turing unseen mass (outcomes seen
            once / n(s, a)) from P̃(s, a, ·) to a uniform distribution over the node's successors
            under any joint action (their values; 0 where a successor has no plan): successors a
            pair's samples happened to miss count in proportion to how often that pair's samples met
            something new, so among plans of equal welfare on M̃ those that stay away from what M̃
            shows next to them (a collision a step away) win.
        The values VERIFYNASH checks are never the pessimistic ones: each plan keeps its constraints
        on values that lie below M̃'s (or on M̃'s), so it passes VERIFYNASH on M̃.
    """

    levels: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 0.6, 0.9)
    swap_rounds: int = 4
    max_candidates: int = 1
    margin_fraction: float = 0.5
    discount: float = 0.999
    confidence: float = 0.0
    smoothing: bool = True


@dataclass
class PlannedCandidate:
    """One planned candidate: its policy and its values on M̃ as the planner computed them."""

    policy: PlannedPolicy
    target: str
    scores: dict[str, float]
    welfare: float
    rank: int = 0
    stats: dict[str, Any] = field(default_factory=dict)


def best_deviation_values(top: PunisherValues, action_sizes: Sequence[int]) -> npt.NDArray[np.float64]:
    """A^j_t(s, a, q) = max_{a'_j ≠ a_j} W^j_t(s, (a'_j, a_−j), q), shape (H, |S̃|, |A|, |Q_j|).

    −∞ when agent j has a single action (it cannot deviate).
    """
    after = np.moveaxis(top.after, 2, -1)  # (H, S, Q, A)
    return np.moveaxis(_best_other(after, action_sizes, top.agent), -1, 2)


def _best_other(w: npt.NDArray[np.float64], action_sizes: Sequence[int], j: int) -> npt.NDArray[np.float64]:
    """max_{a'_j ≠ a_j} w[..., (a'_j, a_−j)] for every joint action a of the last axis (−∞ if |A_j| = 1)."""
    sizes = tuple(int(x) for x in action_sizes)
    if sizes[j] < 2:
        return np.full(w.shape, -np.inf)
    lead = w.shape[:-1]
    v = w.reshape(*lead, *sizes)
    axis = len(lead) + j
    own = _own_index(v.shape, axis)
    arg1 = np.expand_dims(np.argmax(v, axis=axis), axis)
    top1 = np.max(v, axis=axis, keepdims=True)
    top2 = np.max(np.where(arg1 == own, -np.inf, v), axis=axis, keepdims=True)  # second best
    return np.where(own == arg1, top2, top1).reshape(w.shape)


def _own_index(shape: tuple[int, ...], axis: int) -> npt.NDArray[np.int64]:
    view = [1] * len(shape)
    view[axis] = shape[axis]
    return np.arange(shape[axis]).reshape(view)


@dataclass
class _Layer:
    """Nodes (s, q⃗) of one layer t, with code(q⃗) and where their successors sit in layer t + 1."""

    s: npt.NDArray[np.int64]  # (N,) model state
    q: npt.NDArray[np.int64]  # (N, n) machine states
    code: npt.NDArray[np.int64]  # (N,) code(q⃗), mixed radix over |Q_j|
    next_code: npt.NDArray[np.int64] | None = None  # (N,) code(δ(q⃗, L(s))), shared by every successor
    group: npt.NDArray[np.int64] | None = None  # (N,) index of next_code among the layer's distinct ones
    child_of: npt.NDArray[np.int64] | None = None  # (G, |S̃|) node of (s', next code g) in layer t + 1, −1 if none
    nbr_start: npt.NDArray[np.int64] | None = None  # (N + 1,) offsets of each node's successors under any action
    nbr_child: npt.NDArray[np.int64] | None = None  # (E,) those successors (nodes of layer t + 1)


def _forward(model: EmpiricalGame, rms: Sequence[RewardMachine], labels: Sequence[npt.NDArray[np.int64]]) -> list[_Layer]:
    """Every (s, q⃗) reachable from (s₀, q⃗₀) in M̃ under any joint actions, per t = 0 … H."""
    n = len(rms)
    num_s, num_a = model.num_states, model.num_joint_actions
    radix = np.array([rm.size for rm in rms], dtype=np.int64)
    qprod = int(np.prod([int(x) for x in radix], dtype=object))
    if qprod * num_s >= _MAX_CODE:
        raise ValueError(f"too many (state, reward-machine states) combinations to index: {num_s} × {qprod}")
    qstride = np.array([int(np.prod(radix[k + 1 :])) for k in range(n)], dtype=np.int64)
    next_q = [rm.table[:, lab] for rm, lab in zip(rms, labels)]  # (Q_j, S)
    coo = model.matrix.tocoo()
    adj = sp.csr_matrix(
        (np.ones(coo.nnz, dtype=np.int8), (coo.row // num_a, coo.col)), shape=(num_s, num_s)
    )  # s → s' under some joint action (duplicates summed; only the pattern is used)
    adj.sum_duplicates()
    q0 = np.array([[rm.initial for rm in rms]], dtype=np.int64)
    layers = [_Layer(s=np.array([0], dtype=np.int64), q=q0, code=(q0 * qstride).sum(axis=1))]
    for _t in range(model.horizon):
        layer = layers[-1]
        q2 = np.stack([next_q[j][layer.q[:, j], layer.s] for j in range(n)], axis=1)  # (N, n)
        layer.next_code = (q2 * qstride).sum(axis=1)
        codes, layer.group = np.unique(layer.next_code, return_inverse=True)
        layer.group = layer.group.ravel()
        lo, hi = adj.indptr[layer.s], adj.indptr[layer.s + 1]
        lens = hi - lo
        node_of_edge = np.repeat(np.arange(len(layer.s)), lens)
        succ = adj.indices[ranges(lo, lens)]
        key = succ.astype(np.int64) * qprod + layer.next_code[node_of_edge]
        keys, child = np.unique(key, return_inverse=True)
        layer.child_of = np.full((len(codes), num_s), -1, dtype=np.int64)
        layer.child_of[layer.group[node_of_edge], succ] = child.ravel()
        layer.nbr_start = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        layer.nbr_child = child.ravel().astype(np.int64)
        nxt_s = keys // qprod
        rem = keys % qprod
        nxt_q = np.stack([(rem // qstride[j]) % radix[j] for j in range(n)], axis=1)
        layers.append(_Layer(s=nxt_s.astype(np.int64), q=nxt_q.astype(np.int64), code=rem.astype(np.int64)))
    return layers


def _transitions(model: EmpiricalGame, layer: _Layer, num_next: int) -> sp.csr_matrix:
    """The pair → child matrix of one layer: row i·|A| + a is P̃(s_i, a, ·) over the nodes of layer t + 1."""
    num_a = model.num_joint_actions
    rows = (layer.s[:, None] * num_a + np.arange(num_a)[None, :]).ravel()
    sub = model.matrix[rows]
    assert layer.group is not None and layer.child_of is not None
    node_of_entry = np.repeat(np.arange(len(rows)) // num_a, np.diff(sub.indptr))
    cols = layer.child_of[layer.group[node_of_entry], sub.indices]
    return sp.csr_matrix((sub.data.astype(np.float64), cols, sub.indptr), shape=(len(rows), num_next))


def _same_transitions(layer: _Layer, nxt: _Layer) -> bool:
    """Whether layer t's pair → child matrix is layer t + 1's (the same nodes, and the same successor
    nodes by index): typical once the reachable (s, q⃗) have saturated."""
    return (
        len(layer.s) == len(nxt.s) and nxt.child_of is not None and layer.child_of is not None
        and np.array_equal(layer.s, nxt.s) and np.array_equal(layer.group, nxt.group)
        and np.array_equal(layer.child_of, nxt.child_of)
    )


@dataclass
class _Options:
    """Per node of one layer and option o: the plan's values and, for t < H, the plan itself.

    values/low/objective are dropped once the layer above has been backed up.
    """

    values: npt.NDArray[np.float64] | None  # (N, O, n) J^j of the option's plan on M̃
    low: npt.NDArray[np.float64] | None  # (N, O, n) its pessimistic J^j (PlannerConfig.confidence, smoothing)
    valid: npt.NDArray[np.bool_]  # (N, O) the option exists (its constraints and promise hold)
    objective: npt.NDArray[np.float64] | None  # (N, O) the pessimistic discounted welfare the planner maximizes
    action: npt.NDArray[np.int64] | None = None  # (N, O) joint action of the option's plan (t < H)
    canon: npt.NDArray[np.int64] | None = None  # (N, O) the smallest option with the same plan, −1 invalid
    exc_owner: npt.NDArray[np.int64] | None = None  # (X,) node · O + option, sorted
    exc_child: npt.NDArray[np.int64] | None = None  # (X,) child node in layer t + 1
    exc_option: npt.NDArray[np.int64] | None = None  # (X,) its canonical option (never 0)


def plan_candidates(
    model: EmpiricalGame,
    rms: Sequence[RewardMachine],
    tops: Sequence[PunisherValues],
    *,
    margin: float,
    labels: Sequence[npt.NDArray[np.int64]] | None = None,
    config: PlannerConfig | None = None,
    on_progress: ProgressCallback | None = None,
) -> list[PlannedCandidate]:
    """Plan welfare-maximizing joint policies on M̃ × ℛ⃗ whose every node keeps h^j ≤ margin.

    Args:
        model: M̃ from BFS-ESTIMATE.
        rms: ℛ_j per agent, in the model's agent order.
        tops: the punisher values of ``nash.minmax.solve_deviated_game`` per agent.
        margin: ε − δ, the acceptance margin of VERIFYNASH.
        labels: per agent, the reward-machine label of every model state (computed if omitted).
        config: planner settings.
        on_progress: called with ("planning", steps done, H) (``marl_spec.progress``).

    Returns:
        Up to ``config.max_candidates`` distinct plans, best welfare on M̃ first (possibly empty
        when no plan satisfies the local constraints at the root).
    """
    config = config or PlannerConfig()
    n = len(rms)
    agents = list(model.agents)
    if labels is None:
        labels = [np.array([rm.label(s) for s in model.states], dtype=np.int64) for rm in rms]
    m = float(margin) * float(config.margin_fraction) - _TOL
    horizon = model.horizon
    num_a = model.num_joint_actions
    layers = _forward(model, rms, labels)
    reward = [top.reward for top in tops]  # (S, Q_j)
    samples, unseen = _pair_samples(model)
    if not config.smoothing:
        unseen = np.zeros_like(unseen)
    theta, theta_p = _thresholds(model, layers, tops, samples, m, float(margin) - _TOL, float(config.confidence))
    binding = [j for j in range(n) if any(bool(np.any(th[:, j] > 0.0)) for th in theta)]
    targets: list[tuple[int, float] | None] = [None] + [(j, w) for j in binding for w in config.levels]
    num_o = len(targets)
    # t = H: the last reward only; every option of a node is the same (empty) plan
    last = layers[horizon]
    r_h = np.stack([reward[j][last.s, last.q[:, j]] for j in range(n)], axis=1).astype(np.float64)
    valid = np.ones((len(last.s), num_o), dtype=bool)
    for o, tgt in enumerate(targets):
        if tgt is not None:
            valid[:, o] = r_h[:, tgt[0]] >= tgt[1] - _TOL
    options: list[_Options] = [None] * (horizon + 1)  # type: ignore[list-item]
    values_h = np.repeat(r_h[:, None, :], num_o, axis=1)
    options[horizon] = _Options(
        values=values_h, low=values_h, valid=valid,
        objective=np.repeat(r_h.sum(axis=1)[:, None], num_o, axis=1), canon=np.where(valid, 0, -1),
    )
    stats: dict[str, Any] = {
        "nodes": int(sum(len(layer.s) for layer in layers)), "edges": 0, "infeasible_pairs": 0,
        "binding_agents": [str(agents[j]) for j in binding], "options": num_o,
    }
    backup = _Backup(
        n, num_a, reward, targets, binding, tuple(config.levels), float(config.discount), config, stats, samples, unseen,
    )
    trans: sp.csr_matrix | None = None
    for t in range(horizon - 1, -1, -1):
        if trans is None or not _same_transitions(layers[t], layers[t + 1]):
            trans = _transitions(model, layers[t], len(layers[t + 1].s))
        stats["edges"] += int(trans.nnz)
        options[t] = backup(layers[t], options[t + 1], trans, theta[t], theta_p[t] if theta_p else None)
        theta[t] = None  # type: ignore[call-overload]
        if theta_p:
            theta_p[t] = None  # type: ignore[call-overload]
        if t > 0:
            options[t + 1].values = options[t + 1].low = options[t + 1].objective = None  # no longer needed
        if on_progress is not None:
            on_progress("planning", horizon - t, horizon)
    return _extract(model, agents, layers, options, targets, config, stats)


def _thresholds(
    model: EmpiricalGame, layers: Sequence[_Layer], tops: Sequence[PunisherValues], samples: npt.NDArray[np.float64],
    m: float, m_full: float, beta: float,
) -> tuple[list[npt.NDArray[np.float64]], list[npt.NDArray[np.float64]]]:
    """The incentive thresholds A^j_t(x, a) − m on E[J^j_{t+1}] per layer and (node, joint action) pair,
    and (β > 0) the pessimistic ones: every deviation's W^j raised by β standard errors, less the whole
    margin ``m_full``."""
    n = len(tops)
    theta, theta_p = [], []
    raise_w = [_deviation_errors(model, top, samples, beta) for top in tops] if beta > 0 else None
    for t, layer in enumerate(layers[:-1]):
        after = [tops[j].after[t][layer.s, :, layer.q[:, j]] for j in range(n)]
        theta.append(np.stack([_best_other(w, model.action_sizes, j).ravel() for j, w in enumerate(after)], axis=1) - m)
        if raise_w is not None:
            high = [w + raise_w[j][t][layer.s, :, layer.q[:, j]] for j, w in enumerate(after)]
            theta_p.append(np.stack([_best_other(w, model.action_sizes, j).ravel() for j, w in enumerate(high)], axis=1) - m_full)
    return theta, theta_p


def _deviation_errors(
    model: EmpiricalGame, top: PunisherValues, samples: npt.NDArray[np.float64], beta: float
) -> npt.NDArray[np.float64]:
    """β standard errors of W^j_t(s, a, q) = E_P̃(s, a)[V^⊤_{t+1}(s', δ(q, s))], shape (H, |S̃|, |A|, |Q_j|)."""
    horizon, num_s, num_a, num_q = top.after.shape
    out = np.zeros(top.after.shape)
    if beta <= 0:
        return out
    idx = np.broadcast_to(top.next_q.T[:, None, :], (num_s, num_a, num_q))
    scale = beta / np.sqrt(np.maximum(samples, 1.0)).reshape(num_s, num_a, 1)
    for t in range(horizon):
        sq = np.take_along_axis(np.asarray(model.matrix @ top.values[t + 1] ** 2).reshape(num_s, num_a, num_q), idx, axis=2)
        out[t] = np.sqrt(np.maximum(sq - top.after[t] ** 2, 0.0)) * scale
    return out


def _pair_samples(model: EmpiricalGame) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per model row s·|A| + a: the samples n(s, a) and the Good–Turing unseen mass (outcomes seen once / n);
    on the true model (``model.exact``) n = ∞ and nothing is unseen."""
    counts = [c for row in model.counts for c in row]
    if model.exact:
        return np.full(len(counts), np.inf), np.zeros(len(counts))
    total = np.array([float(c.sum()) for c in counts])
    once = np.array([float(np.count_nonzero(c == 1)) for c in counts])
    return total, np.minimum(once / np.maximum(total, 1.0), 1.0)


@dataclass
class _Backup:
    """One backward step: the options of layer t from those of layer t + 1.

    Option o > 0 is the target (j, w) "J^j ≥ w". With λ the pair's unseen mass (0 without
    ``PlannerConfig.smoothing``) and N(x) the node's successors under any joint action, the
    objective uses Ê with β = 0 and, with ``confidence`` β > 0, the constraints and promises use

        Ê[V] = (1 − λ) E_P̃[V] + λ · mean_{x' ∈ N(x)} V(x') − β sqrt(Var_P̃(V) / n(s, a))

    of the pessimistic J (the standard error is the one of option 0 on every child: the knapsack's
    swaps move the mean only); otherwise E_P̃[J]. A pair with option 0 on every child meets the
    promises w with w − r^j ≤ E[J^j]: since the levels are sorted, those are the first ``count``
    levels, so the pairs × options feasibility is a comparison with a count per (pair, agent),
    and the pairs to repair are generated from counts too.
    """

    n: int
    num_a: int
    reward: Sequence[npt.NDArray[np.int64]]
    targets: Sequence[tuple[int, float] | None]
    binding: Sequence[int]
    levels: tuple[float, ...]
    gamma: float
    config: PlannerConfig
    stats: dict[str, Any]
    samples: npt.NDArray[np.float64]  # n(s, a) per model row
    unseen: npt.NDArray[np.float64]  # λ(s, a) per model row

    def __post_init__(self) -> None:
        order = np.argsort(np.asarray(self.levels, dtype=np.float64), kind="stable")
        self.sorted_levels = np.asarray(self.levels, dtype=np.float64)[order]
        rank = np.empty(len(order), dtype=np.int64)
        rank[order] = np.arange(len(order))
        k = len(self.levels)
        # option o = 1 + b·k + i is (binding[b], levels[i]); its sorted level position rank[i]
        self.opt_agent = np.repeat(np.arange(len(self.binding)), k)  # b per option o ≥ 1
        self.opt_rank = np.tile(rank, len(self.binding))
        self.option_at = np.empty((len(self.binding), k), dtype=np.int64)  # (b, sorted position) → o
        self.option_at[self.opt_agent, self.opt_rank] = 1 + np.arange(len(self.binding) * k)

    def _counts(
        self, x: npt.NDArray[np.float64], r: npt.NDArray[np.float64], values: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.int64]:
        """How many sorted levels w satisfy w − r − tol ≤ x, per entry (``values``: the distinct r, sorted)."""
        out = np.empty(len(x), dtype=np.int64)
        if len(values) == 1:
            return np.searchsorted(self.sorted_levels - values[0] - _TOL, x, side="right")
        for v in values.tolist():
            sel = r == v
            out[sel] = np.searchsorted(self.sorted_levels - v - _TOL, x[sel], side="right")
        return out

    def _pessimistic(
        self, trans: sp.csr_matrix, layer: _Layer, v: npt.NDArray[np.float64], lam: npt.NDArray[np.float64],
        se_scale: npt.NDArray[np.float64], node_of_pair: npt.NDArray[np.int64],
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Per pair, for child values v (N', k): Ê[v] and its part that no swap of child options moves
        (λ · the neighbourhood mean − the standard error)."""
        mean_sq = trans @ np.concatenate([v, v * v], axis=1)
        k = v.shape[1]
        mean, sq = mean_sq[:, :k], mean_sq[:, k:]
        assert layer.nbr_start is not None and layer.nbr_child is not None
        nbr = np.add.reduceat(v[layer.nbr_child], layer.nbr_start[:-1], axis=0) / np.diff(layer.nbr_start)[:, None]
        fixed = lam[:, None] * nbr[node_of_pair] - np.sqrt(np.maximum(sq - mean * mean, 0.0)) * se_scale[:, None]
        return (1.0 - lam)[:, None] * mean + fixed, fixed

    def __call__(
        self, layer: _Layer, child: _Options, trans: sp.csr_matrix, theta: npt.NDArray[np.float64],
        theta_p: npt.NDArray[np.float64] | None,
    ) -> _Options:
        n, num_a, num_o = self.n, self.num_a, len(self.targets)
        assert child.values is not None and child.low is not None and child.objective is not None
        num_n = len(layer.s)
        node_of_pair = np.repeat(np.arange(num_n), num_a)
        rows = (layer.s[:, None] * num_a + np.arange(num_a)[None, :]).ravel()
        lam = self.unseen[rows]
        se_scale = float(self.config.confidence) / np.sqrt(np.maximum(self.samples[rows], 1.0))
        r = np.stack([self.reward[j][layer.s, layer.q[:, j]] for j in range(n)], axis=1).astype(np.float64)  # (N, n)
        valid0 = child.valid[:, 0]
        # the objective with option 0 everywhere, smoothed (a child without a plan counts 0)
        obj0 = np.where(valid0, child.objective[:, 0], 0.0)[:, None]
        best_child = np.where(child.valid[:, :, None], child.values, -np.inf).max(axis=1)
        smoothed = bool(lam.any())
        # one pass over the pair → child matrix for every expectation (each column is summed on its own, in
        # the same order as by a product of its own): children without an option, J_{t+1} with option 0
        # everywhere, the most J^j any child option gives, and (no unseen mass: Ê = E_P̃) the objective
        columns = [(~valid0).astype(np.float64)[:, None], child.values[:, 0, :],
                   np.where(np.isfinite(best_child), best_child, 0.0)]
        expected = trans @ np.concatenate(columns if smoothed else [*columns, obj0], axis=1)
        pair_ok = expected[:, 0] == 0  # every child has an option
        e0 = expected[:, 1 : 1 + n]  # (P, n) E_P̃[J_{t+1}] with option 0 everywhere
        best_nominal = expected[:, 1 + n : 1 + 2 * n]  # the most E[J^j] any assignment gives
        if smoothed:
            pw0 = self._pessimistic(trans, layer, obj0, lam, np.zeros(len(lam)), node_of_pair)[0][:, 0]
        else:
            pw0 = expected[:, 1 + 2 * n]
        if theta_p is None:  # the constraints and promises on M̃ as estimated
            step = _Step(r, node_of_pair, pair_ok, e0, e0, pw0, np.zeros(len(lam)), theta, trans, child, lam)
            out = self._choose(step, np.arange(num_n), e0, best_nominal, child.values, np.ones(len(lam)))
        else:
            # the pessimistic J with option 0 everywhere, and the most any assignment gives
            low0 = np.where(valid0[:, None], child.low[:, 0, :], 0.0)
            pe0, fixed = self._pessimistic(trans, layer, low0, lam, se_scale, node_of_pair)  # (P, n)
            best_low = np.where(child.valid[:, :, None], child.low, -np.inf).max(axis=1)
            best_low = (1.0 - lam)[:, None] * (trans @ np.where(np.isfinite(best_low), best_low, 0.0)) + fixed
            step = _Step(r, node_of_pair, pair_ok, e0, pe0, pw0, lam, theta_p, trans, child, lam)
            out = self._choose(step, np.arange(num_n), pe0, best_low, child.low, 1.0 - lam)
            if not out.ok[:, 0].all():
                # where no plan keeps them (typically A^j ≈ J^j ≈ 1: nothing to gain by deviating), as on M̃
                fall = np.nonzero(~out.ok[:, 0])[0]
                step.theta = theta
                out.merge(self._choose(step, fall, e0, best_nominal, child.values, np.ones(len(lam))), fall, num_o)
        action = np.where(out.ok, out.action, -1)
        canon = _canonical(action, out.valid, out.exc_owner, out.exc_child, out.exc_option)
        return _Options(
            values=out.values, low=out.low, valid=out.valid, objective=np.where(out.ok, out.best, -np.inf),
            action=action, canon=canon, exc_owner=out.exc_owner, exc_child=out.exc_child, exc_option=out.exc_option,
        )

    def _choose(
        self, step: _Step, nodes: npt.NDArray[np.int64], expect: npt.NDArray[np.float64], upper: npt.NDArray[np.float64],
        basis: npt.NDArray[np.float64], scale: npt.NDArray[np.float64],
    ) -> _Choice:
        """The best action per (node, option) of ``nodes`` when the constraints and promises are kept on
        ``expect`` (per pair, with option 0 on every child; ``upper`` the most any assignment gives),
        the knapsack swapping child options of ``basis`` (moving ``expect`` by ``scale`` · p · change)."""
        n, num_a, targets = self.n, self.num_a, self.targets
        child, trans, r = step.child, step.trans, step.r
        assert child.values is not None and child.low is not None and child.canon is not None
        num_n = len(nodes)
        num_o = len(targets)
        pairs_all = (nodes[:, None] * num_a + np.arange(num_a)[None, :]).ravel()  # global pair indices

        def at(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
            # the pairs of ``nodes``: every pair when they are all the layer's nodes (read only, no copy)
            return a if num_n == len(step.r) else a[pairs_all]

        num_p = len(pairs_all)
        node_of_pair = at(step.node_of_pair)  # global node of each pair
        theta, ex, up = at(step.theta), at(expect), at(upper)
        pair_ok = at(step.pair_ok)
        inc_ok = pair_ok & _rows_all(theta <= ex)
        inc_hope = pair_ok & _rows_all(theta <= up + 1e-12)
        # promise levels met with option 0 everywhere (count) and with the best options (count_up)
        nb = len(self.binding)
        count = np.zeros((num_p, nb), dtype=np.int64)
        count_up = np.zeros((num_p, nb), dtype=np.int64)
        for b, j in enumerate(self.binding):
            rj = r[node_of_pair, j]
            distinct = np.unique(r[nodes, j])  # those of rj: each node's reward, once per joint action
            count[:, b] = self._counts(ex[:, j], rj, distinct)
            count_up[:, b] = self._counts(up[:, j] + 1e-12, rj, distinct)
        feasible = np.empty((num_p, num_o), dtype=bool)
        feasible[:, 0] = inc_ok
        feasible[:, 1:] = inc_ok[:, None] & (count[:, self.opt_agent] > self.opt_rank[None, :])
        # pairs to repair: not feasible but not hopeless, per option (local pair positions)
        bad_p = [np.nonzero(inc_hope & ~inc_ok)[0]]
        bad_o = [np.zeros(len(bad_p[0]), dtype=np.int64)]
        for b in range(nb):
            lo = np.where(inc_ok, count[:, b], 0)
            hi = np.where(inc_hope, count_up[:, b], 0)
            reps = np.maximum(hi - lo, 0)
            p = np.repeat(np.arange(num_p), reps)
            pos = np.arange(len(p)) - np.repeat(np.cumsum(reps) - reps, reps) + np.repeat(lo, reps)
            bad_p.append(p)
            bad_o.append(self.option_at[b, pos])
        bad_p_a, bad_o_a = np.concatenate(bad_p), np.concatenate(bad_o)
        rsum = r.sum(axis=1)[node_of_pair]
        pw0 = at(step.pw0)
        welfare = np.where(feasible, (self.gamma * np.where(inc_ok, pw0, -np.inf) + rsum)[:, None], -np.inf)  # (P, O)
        item = edge = opt = np.zeros(0, dtype=np.int64)
        if len(bad_p_a):
            self.stats["infeasible_pairs"] += int(len(bad_p_a))
            need = theta[bad_p_a] - ex[bad_p_a]
            k = np.nonzero(bad_o_a > 0)[0]
            jb = np.asarray(self.binding, dtype=np.int64)[self.opt_agent[bad_o_a[k] - 1]]
            tw = np.asarray([tgt[1] for tgt in targets[1:]], dtype=np.float64)  # type: ignore[index]
            promise = tw[bad_o_a[k] - 1] - r[node_of_pair[bad_p_a[k]], jb] - _TOL
            need[k, jb] = np.maximum(theta[bad_p_a[k], jb], promise) - ex[bad_p_a[k], jb]
            glob = pairs_all[bad_p_a]
            loss, item, edge, opt = _repair(glob, need, trans, child, self.config, basis, scale[glob], 1.0 - step.lam_objective[glob])
            ok = np.isfinite(loss)
            welfare[bad_p_a[ok], bad_o_a[ok]] = self.gamma * (pw0[bad_p_a[ok]] - loss[ok]) + rsum[bad_p_a[ok]]
        # the best action per (node, option) (ties: the lowest joint-action index)
        wel_na = welfare.reshape(num_n, num_a, num_o)
        best = wel_na.max(axis=1)  # (M, O)
        ok_node = np.isfinite(best)
        choose = np.argmax(wel_na >= best[:, None, :] - 1e-12, axis=1)  # (M, O)
        pairs = nodes[:, None] * num_a + choose  # global chosen pairs
        # the chosen plans' values: option 0 on every child, plus the swaps of repaired pairs
        rn = r[nodes]
        values = rn[:, None, :] + step.e0[pairs]  # (M, O, n)
        low = values if step.pe0 is step.e0 else rn[:, None, :] + step.pe0[pairs]
        exc_owner = exc_child = exc_opt = np.zeros(0, dtype=np.int64)
        if len(item):
            loc_p, own_o = bad_p_a[item], bad_o_a[item]  # local pair position, option
            loc_n = loc_p // num_a
            chosen = ok_node[loc_n, own_o] & (choose[loc_n, own_o] == loc_p % num_a)
            loc_n, own_o, edge, opt = loc_n[chosen], own_o[chosen], edge[chosen], opt[chosen]
            gp = pairs_all[loc_p[chosen]]
            owner = loc_n * num_o + own_o  # local owner
            exc_child = trans.indices[edge].astype(np.int64)
            pr = trans.data[edge, None]
            gain = pr * (child.values[exc_child, opt, :] - child.values[exc_child, 0, :])
            gain_low = pr * (child.low[exc_child, opt, :] - child.low[exc_child, 0, :]) * (1.0 - step.lam[gp])[:, None]
            for out, g in ((values, gain), (low, gain_low))[: 1 if low is values else 2]:
                flat = out.reshape(num_n * num_o, n)
                for j in range(n):
                    flat[:, j] += np.bincount(owner, weights=g[:, j], minlength=num_n * num_o)
            # exceptions keep their canonical child option; a swap to a copy of option 0 is none
            copt = child.canon[exc_child, opt]
            keep = copt != 0
            owner = nodes[loc_n[keep]] * num_o + own_o[keep]  # global owner
            order = np.lexsort((exc_child[keep], owner))
            exc_owner, exc_child, exc_opt = owner[order], exc_child[keep][order], copt[keep][order]
        valid = ok_node.copy()
        kept = low if basis is child.low else values  # the values the promises were kept on
        for o, tgt in enumerate(targets):
            if tgt is not None:
                valid[:, o] &= kept[:, o, tgt[0]] >= tgt[1] - 1e-6
        return _Choice(values, low, valid, ok_node, best, choose, exc_owner, exc_child, exc_opt)


@dataclass
class _Step:
    """What both passes of one backward step share (per pair unless said)."""

    r: npt.NDArray[np.float64]  # (N, n)
    node_of_pair: npt.NDArray[np.int64]
    pair_ok: npt.NDArray[np.bool_]
    e0: npt.NDArray[np.float64]  # E_P̃[J_{t+1}], option 0 everywhere
    pe0: npt.NDArray[np.float64]  # its pessimistic Ê
    pw0: npt.NDArray[np.float64]  # Ê of the objective
    lam: npt.NDArray[np.float64]  # the unseen mass of the pessimistic J (0 when the constraints are M̃'s)
    theta: npt.NDArray[np.float64]
    trans: sp.csr_matrix
    child: _Options
    lam_objective: npt.NDArray[np.float64]  # the unseen mass of the objective


@dataclass
class _Choice:
    """The chosen plans of a set of nodes (per node, option)."""

    values: npt.NDArray[np.float64]
    low: npt.NDArray[np.float64]
    valid: npt.NDArray[np.bool_]
    ok: npt.NDArray[np.bool_]
    best: npt.NDArray[np.float64]
    action: npt.NDArray[np.int64]
    exc_owner: npt.NDArray[np.int64]
    exc_child: npt.NDArray[np.int64]
    exc_option: npt.NDArray[np.int64]

    def merge(self, other: _Choice, nodes: npt.NDArray[np.int64], num_o: int) -> None:
        """Take ``other``'s plans (for ``nodes``) wherever this choice has none."""
        take = ~self.ok[nodes] & other.ok  # (M, O)
        ii, oo = np.nonzero(take)
        gi = nodes[ii]
        for mine, theirs in ((self.values, other.values), (self.low, other.low)):
            mine[gi, oo] = theirs[ii, oo]
        self.valid[gi, oo] = other.valid[ii, oo]
        self.best[gi, oo] = other.best[ii, oo]
        self.action[gi, oo] = other.action[ii, oo]
        self.ok[gi, oo] = True
        taken = np.zeros(len(self.ok) * num_o, dtype=bool)
        taken[gi * num_o + oo] = True
        sel = taken[other.exc_owner]
        owner = np.concatenate([self.exc_owner, other.exc_owner[sel]])
        child = np.concatenate([self.exc_child, other.exc_child[sel]])
        order = np.lexsort((child, owner))
        self.exc_owner, self.exc_child = owner[order], child[order]
        self.exc_option = np.concatenate([self.exc_option, other.exc_option[sel]])[order]


def _canonical(
    action: npt.NDArray[np.int64], valid: npt.NDArray[np.bool_], exc_owner: npt.NDArray[np.int64],
    exc_child: npt.NDArray[np.int64], exc_opt: npt.NDArray[np.int64],
) -> npt.NDArray[np.int64]:
    """Per (node, option): the smallest option of the node whose plan is the same (−1: invalid).

    Two plans are the same when they play the same joint action and send every successor to the
    same (canonical) child option; successors without an exception go to option 0.
    """
    num_n, num_o = valid.shape
    num_a = int(action.max()) + 1 if action.size else 1
    canon = np.full((num_n, num_o), -1, dtype=np.int64)
    has = np.zeros(num_n * num_o, dtype=bool)
    has[exc_owner] = True
    has = has.reshape(num_n, num_o)
    ii, oo = np.nonzero(valid & ~has)  # row-major: by node, then option
    if len(ii):
        _, first, inv = np.unique(ii * num_a + action[ii, oo], return_index=True, return_inverse=True)
        canon[ii, oo] = oo[first][inv.ravel()]
    ii, oo = np.nonzero(valid & has)
    if len(ii):
        owners = ii * num_o + oo
        lo = np.searchsorted(exc_owner, owners, side="left")
        hi = np.searchsorted(exc_owner, owners, side="right")
        seen: dict[tuple[int, ...], int] = {}
        child_l, opt_l = exc_child.tolist(), exc_opt.tolist()
        for i, o, a, b in zip(ii.tolist(), oo.tolist(), lo.tolist(), hi.tolist()):
            key = (i, int(action[i, o]), *child_l[a:b], -1, *opt_l[a:b])
            canon[i, o] = seen.setdefault(key, o)
    return canon


def _rows_all(cond: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """``np.all(cond, axis=1)`` for a matrix with a few columns (one per agent), column by column:
    numpy's reduction along short rows costs more than the comparisons that made them."""
    out = cond[:, 0].copy()
    for j in range(1, cond.shape[1]):
        out &= cond[:, j]
    return out


def _rows_any(cond: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """``np.any(cond, axis=1)`` column by column (as ``_rows_all``)."""
    out = cond[:, 0].copy()
    for j in range(1, cond.shape[1]):
        out |= cond[:, j]
    return out


def _segments(keys: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Start positions of the runs of equal values in the sorted array ``keys`` (non-empty)."""
    return np.concatenate([[0], np.nonzero(np.diff(keys))[0] + 1])


def _first_max(values: npt.NDArray[np.float64], starts: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Per segment (``starts``): the maximum and the position of its first occurrence (argmax's rule)."""
    best = np.maximum.reduceat(values, starts)
    seg = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(values))))
    pos = np.where(values == best[seg], np.arange(len(values)), len(values))
    return best, np.minimum.reduceat(pos, starts)


def _repair(
    bad: npt.NDArray[np.int64],
    need: npt.NDArray[np.float64],
    trans: sp.csr_matrix,
    child: _Options,
    config: PlannerConfig,
    basis: npt.NDArray[np.float64],
    scale: npt.NDArray[np.float64],
    objective_scale: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Close the deficits ``need`` (B, n) of infeasible pairs ``bad`` (B,) by reassigning child options.

    A swap on an edge of item b moves the constraint's expectation by ``scale[b]`` · p · (the change of
    ``basis``, the child values the constraints are kept on), and the objective by
    ``objective_scale[b]`` · p · (the change of the child's objective).

    Returns the welfare lost per item (inf where not repaired) and the (item, edge, option)
    reassignments of the repaired items (edges not listed keep option 0; an edge is an entry of
    ``trans``). The candidates of an edge are its child's canonical options (a copy of a smaller
    option has the same values and welfare, and would lose every tie to it); an item's edges, and
    an edge's candidates, are contiguous, so every per-item choice is a segment reduction.
    """
    assert child.objective is not None and child.canon is not None
    lo, hi = trans.indptr[bad], trans.indptr[bad + 1]
    lens = hi - lo
    assert np.all(lens > 0)  # every (s, a) of M̃ has a successor
    owner = np.repeat(np.arange(len(bad)), lens)  # bad-pair position of each edge
    starts = np.cumsum(lens) - lens  # first edge of each item
    edges = np.arange(int(lens.sum())) - np.repeat(starts, lens) + np.repeat(lo, lens)
    ec, pr = trans.indices[edges], trans.data[edges]
    num_o = child.valid.shape[1]
    ce, co = np.nonzero(child.canon[ec] == np.arange(num_o)[None, :])  # candidates (edge, option), by edge
    cc = ec[ce]
    dv = (basis[cc, co, :] - basis[cc, :1, :][:, 0, :]) * pr[ce, None] * scale[owner[ce], None]  # gain over option 0
    dl = (child.objective[cc, 0] - child.objective[cc, co]) * pr[ce] * objective_scale[owner[ce]]  # welfare lost
    edge_start = _segments(ce)  # every edge has option 0 among its candidates
    num_b = len(bad)
    # (a) one swap that closes every deficit at the least welfare
    closes = _rows_all(dv >= need[owner[ce]] - 1e-15) & np.isfinite(dl)
    single = np.where(closes, dl, np.inf)
    e_best, e_first = _first_max(-single, edge_start)
    e_best = -e_best
    e_arg = co[e_first]
    best_single = np.minimum.reduceat(e_best, starts)
    # (b) greedy rounds over the current assignment, on the edges of the items still short
    cur = edge_start.copy()  # the current candidate of every edge (option 0)
    rem = need.copy()
    lost = np.zeros(num_b)
    for _ in range(config.swap_rounds):
        active = _rows_any(rem > 1e-15)
        if not active.any():
            break
        sub = np.nonzero(active[owner[ce]])[0]  # candidates of the active items' edges
        se = ce[sub]
        rem_c = rem[owner[se]]
        new_rem = rem_c - (dv[sub] - dv[cur[se]])
        reduction = np.maximum(rem_c, 0.0).sum(axis=1) - np.maximum(new_rem, 0.0).sum(axis=1)
        extra = dl[sub] - dl[cur[se]]
        score = np.where((reduction > 1e-15) & np.isfinite(dl[sub]), reduction / (np.maximum(extra, 0.0) + 1e-9), -np.inf)
        seg = _segments(se)
        e_score, e_pos = _first_max(score, seg)  # per active edge
        act_edges = se[seg]
        best_score, first = _first_max(e_score, _segments(owner[act_edges]))  # per active item: the first best edge
        keep = np.isfinite(best_score)
        if not keep.any():
            break
        first = first[keep]
        chosen = act_edges[first]
        k_new = sub[e_pos[first]]
        b = owner[chosen]
        rem[b] -= dv[k_new] - dv[cur[chosen]]
        lost[b] += dl[k_new] - dl[cur[chosen]]
        cur[chosen] = k_new
    greedy_ok = _rows_all(rem <= 1e-12)
    greedy_loss = np.where(greedy_ok, lost, np.inf)
    use_single = best_single <= greedy_loss
    result = np.where(use_single, best_single, greedy_loss)
    # assignments
    asg_items: list[npt.NDArray[np.int64]] = []
    asg_edges: list[npt.NDArray[np.int64]] = []
    asg_opts: list[npt.NDArray[np.int64]] = []
    sel = use_single & np.isfinite(best_single)
    if np.any(sel):
        # the edge achieving the single best for each selected item (the first one)
        _, firsts = _first_max(-e_best, starts)
        firsts = firsts[sel]
        asg_items.append(owner[firsts])
        asg_edges.append(edges[firsts])
        asg_opts.append(e_arg[firsts])
    gsel = ~use_single & np.isfinite(greedy_loss)
    if np.any(gsel):
        cur_o = co[cur]
        ge = np.nonzero(gsel[owner] & (cur_o > 0))[0]
        asg_items.append(owner[ge])
        asg_edges.append(edges[ge])
        asg_opts.append(cur_o[ge])
    if asg_edges:
        return result, np.concatenate(asg_items), np.concatenate(asg_edges), np.concatenate(asg_opts)
    empty = np.zeros(0, dtype=np.int64)
    return result, empty, empty, empty


def _extract(
    model: EmpiricalGame,
    agents: list[AgentID],
    layers: list[_Layer],
    options: list[_Options],
    targets: Sequence[tuple[int, float] | None],
    config: PlannerConfig,
    stats: dict[str, Any],
) -> list[PlannedCandidate]:
    """Distinct root options as PlannedPolicy objects, best objective (the planner's pessimistic
    discounted welfare) first, then best welfare on M̃."""
    root = options[0]
    assert root.values is not None and root.canon is not None and root.objective is not None
    order = sorted(
        (o for o in range(len(targets)) if root.valid[0, o]),
        key=lambda o: (-round(float(root.objective[0, o]), 12), -round(float(root.values[0, o].sum()), 12), o),  # type: ignore[index]
    )
    out: list[PlannedCandidate] = []
    seen: set[tuple[float, ...]] = set()
    for o in order:
        key = tuple(np.round(root.values[0, o], 9).tolist())
        if key in seen:
            continue
        seen.add(key)
        tgt = targets[o]
        desc = "best welfare" if tgt is None else f"best welfare with J[{agents[tgt[0]]}] ≥ {tgt[1]:g}"
        policy = PlannedPolicy(agents, model.joint_actions, _plan_tables(model, layers, options, int(root.canon[0, o])), default=0, description=desc)
        scores = {str(a): float(v) for a, v in zip(agents, root.values[0, o])}
        out.append(
            PlannedCandidate(
                policy=policy, target=desc, scores=scores, welfare=float(np.mean(root.values[0, o])),
                rank=len(out), stats=dict(stats),
            )
        )
        if len(out) >= config.max_candidates:
            break
    return out


def _plan_tables(model: EmpiricalGame, layers: list[_Layer], options: list[_Options], root_option: int) -> PlanTables:
    """The plan of one (canonical) root option as the policy's tables.

    Plan nodes: the root, option 0 of every node of layers 1 … H − 1 that has one (should the real
    game produce a successor the plan's joint action never produced in M̃, the plan goes on at that
    node's option 0 if M̃ knows the node), and every other option an exception leads to.
    """
    horizon = model.horizon
    num_o = options[0].valid.shape[1]
    empty = np.zeros(0, dtype=np.int64)
    # pass 1: per layer, the nodes of the node table and the extra (node, option ≠ 0) plan nodes
    nodes_t: list[npt.NDArray[np.int64]] = []
    extras_t: list[npt.NDArray[np.int64]] = []  # sorted codes node · O + option
    act0_t: list[npt.NDArray[np.int64]] = []
    exc_t: list[npt.NDArray[np.bool_]] = []  # which exceptions of the layer belong to plan nodes
    extras = np.array([root_option], dtype=np.int64) if root_option != 0 else empty
    for t in range(horizon):
        opt = options[t]
        assert opt.action is not None and opt.exc_owner is not None and opt.exc_child is not None
        assert opt.exc_option is not None
        nodes = np.array([0], dtype=np.int64) if t == 0 else np.nonzero(opt.valid[:, 0])[0]
        nodes = np.union1d(nodes, extras // num_o) if len(extras) else nodes
        act0 = np.where(opt.valid[nodes, 0], opt.action[nodes, 0], -1)
        owners = np.concatenate([nodes[act0 >= 0] * num_o, extras])
        sel = np.isin(opt.exc_owner, owners) if t + 1 < horizon else np.zeros(len(opt.exc_owner), dtype=bool)
        nodes_t.append(nodes)
        extras_t.append(extras)
        act0_t.append(act0)
        exc_t.append(sel)
        extras = np.unique(opt.exc_child[sel] * num_o + opt.exc_option[sel])
    # pass 2: plan ids (the node table's rows, then the extras) and the exceptions by plan id
    offsets = np.concatenate([[0], np.cumsum([len(x) for x in nodes_t])]).astype(np.int64)
    ext_start = int(offsets[-1]) + np.concatenate([[0], np.cumsum([len(x) for x in extras_t])]).astype(np.int64)
    extra_node, extra_option, extra_action, e_plan, e_state, e_opt = [], [], [], [], [], []
    for t in range(horizon):
        opt = options[t]
        nodes, extras = nodes_t[t], extras_t[t]
        ext_i, ext_o = extras // num_o, extras % num_o
        extra_node.append(offsets[t] + np.searchsorted(nodes, ext_i))
        extra_option.append(ext_o)
        extra_action.append(opt.action[ext_i, ext_o])  # type: ignore[index]
        sel = exc_t[t]
        owner = opt.exc_owner[sel]  # type: ignore[index]
        i, o = owner // num_o, owner % num_o
        e_plan.append(np.where(o == 0, offsets[t] + np.searchsorted(nodes, i), ext_start[t] + np.searchsorted(extras, owner)))
        e_state.append(layers[t + 1].s[opt.exc_child[sel]])  # type: ignore[index]
        e_opt.append(opt.exc_option[sel])  # type: ignore[index]
    cat = np.concatenate
    node_state = cat([layers[t].s[nodes_t[t]] for t in range(horizon)])
    exc_plan, exc_state, exc_opt = cat(e_plan).astype(np.int64), cat(e_state).astype(np.int64), cat(e_opt)
    order = np.lexsort((exc_state, exc_plan))
    used = np.unique(np.concatenate([node_state, exc_state]))
    remap = np.full(model.num_states, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    root = 0 if root_option == 0 else int(ext_start[0])
    return PlanTables(
        states=[model.states[s] for s in used.tolist()],
        root=root,
        node_offsets=offsets.tolist(),
        node_state=remap[node_state].tolist(),
        node_q=cat([layers[t].code[nodes_t[t]] for t in range(horizon)]).tolist(),
        node_next_q=cat([layers[t].next_code[nodes_t[t]] for t in range(horizon)]).tolist(),  # type: ignore[index]
        node_action=cat(act0_t).tolist(),
        extra_node=cat(extra_node).tolist(), extra_option=cat(extra_option).tolist(),
        extra_action=cat(extra_action).tolist(),
        exception_plan=exc_plan[order].tolist(), exception_state=remap[exc_state[order]].tolist(),
        exception_option=exc_opt[order].tolist(),
    )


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
