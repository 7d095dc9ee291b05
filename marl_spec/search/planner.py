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

Everything is vectorized per layer t over the (node, joint action) pairs and their successor
edges; the node set is the (s, q⃗) reachable from (s₀, q⃗₀) in M̃ under any joint action.
No simulator step is taken here: the planner's only samples are BFS-ESTIMATE's.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..markov.empirical import EmpiricalGame
from ..nash.minmax import PunisherValues
from ..spectrl.reward_machine import RewardMachine
from ..types import AgentID, EnvState, ProgressCallback
from .candidates import Candidate, CandidateContext
from .planned_policy import PlannedPolicy

__all__ = ["PlannedCandidate", "PlannedCandidates", "PlannerConfig", "plan_candidates", "best_deviation_values"]

_TOL = 1e-9


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the promise-keeping planner.

    Attributes:
        levels: promise levels w of the options "best welfare with J^j ≥ w", kept for every agent
            whose incentive constraint can bind (A^j − margin > 0 at some reachable node).
        swap_rounds: greedy swap rounds per (node, action) when one swap does not close the deficits.
        max_candidates: how many distinct root options to return as candidates.
        margin_fraction: the planner keeps h^j ≤ margin_fraction · (ε − δ) (VERIFYNASH still
            accepts up to ε − δ): what is left over absorbs the estimation error of M̃, so the plan
            does not balance on the edge of the margin the estimate happens to allow.
        discount: the welfare objective (not the constraints) discounts each step by this factor.
            A tie-breaker: among plans of (nearly) equal welfare on M̃ it prefers those finishing
            sooner. A plan that waits because M̃ happens to show a move as certain (all K samples
            succeeded) loses in the real game, where the move can still fail.
    """

    levels: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 0.6, 0.9)
    swap_rounds: int = 4
    max_candidates: int = 1
    margin_fraction: float = 0.5
    discount: float = 0.999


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
    j = top.agent
    after = top.after  # (H, S, A, Q)
    h, num_s, _, num_q = after.shape
    sizes = tuple(int(x) for x in action_sizes)
    n_j = sizes[j]
    if n_j < 2:
        return np.full(after.shape, -np.inf)
    w = after.reshape(h, num_s, *sizes, num_q)
    axis = 2 + j
    top1 = np.max(w, axis=axis, keepdims=True)
    arg1 = np.argmax(w, axis=axis)
    # second-best along the agent's own action axis
    masked = np.where(np.expand_dims(arg1, axis) == _own_index(w.shape, axis), -np.inf, w)
    top2 = np.max(masked, axis=axis, keepdims=True)
    own = _own_index(w.shape, axis)
    best_other = np.where(own == np.expand_dims(arg1, axis), top2, top1)
    return best_other.reshape(after.shape)


def _own_index(shape: tuple[int, ...], axis: int) -> npt.NDArray[np.int64]:
    view = [1] * len(shape)
    view[axis] = shape[axis]
    return np.arange(shape[axis]).reshape(view)


@dataclass
class _Layer:
    """Nodes (s, q⃗) of one layer t and the successor edges of all their (node, action) pairs."""

    s: npt.NDArray[np.int64]  # (N,)
    q: npt.NDArray[np.int64]  # (N, n)
    edge_pair: npt.NDArray[np.int64] | None = None  # (E,) pair = node * |A| + a
    edge_child: npt.NDArray[np.int64] | None = None  # (E,) node index in layer t+1
    edge_state: npt.NDArray[np.int64] | None = None  # (E,) s'
    edge_prob: npt.NDArray[np.float64] | None = None  # (E,)
    pair_start: npt.NDArray[np.int64] | None = None  # (P + 1,) edge offsets per pair
    key: npt.NDArray[np.int64] | None = None  # (N,) sorted codes s · Π|Q_j| + code(q⃗)
    next_code: npt.NDArray[np.int64] | None = None  # (N,) code(q⃗') of every successor of node i


def _forward(model: EmpiricalGame, rms: Sequence[RewardMachine], labels: Sequence[npt.NDArray[np.int64]]) -> list[_Layer]:
    """Every (s, q⃗) reachable from (s₀, q⃗₀) in M̃ under any joint actions, per t = 0 … H."""
    n = len(rms)
    num_a = model.num_joint_actions
    mat = model.matrix
    indptr, indices, data = mat.indptr, mat.indices, mat.data
    next_q = [rm.table[:, lab] for rm, lab in zip(rms, labels)]  # (Q_j, S)
    radix = np.array([rm.size for rm in rms], dtype=np.int64)
    qstride = np.array([int(np.prod(radix[k + 1 :])) for k in range(n)], dtype=np.int64)
    qprod = int(np.prod(radix))
    q0 = np.array([[rm.initial for rm in rms]], dtype=np.int64)
    layers = [_Layer(s=np.array([0], dtype=np.int64), q=q0, key=(q0 * qstride).sum(axis=1))]
    for _t in range(model.horizon):
        layer = layers[-1]
        q2 = np.stack([next_q[j][layer.q[:, j], layer.s] for j in range(n)], axis=1)  # (N, n)
        rows = (layer.s[:, None] * num_a + np.arange(num_a)[None, :]).ravel()  # pair p = i*|A| + a
        starts, ends = indptr[rows], indptr[rows + 1]
        lens = ends - starts
        pair_start = np.concatenate([[0], np.cumsum(lens)])
        total = int(pair_start[-1])
        pair_of_edge = np.repeat(np.arange(len(rows)), lens)
        pos = np.arange(total) - pair_start[pair_of_edge] + starts[pair_of_edge]
        child_s = indices[pos].astype(np.int64)
        prob = data[pos].astype(np.float64)
        node_of_edge = pair_of_edge // num_a
        layer.next_code = (q2 * qstride).sum(axis=1)
        child_key = child_s * qprod + layer.next_code[node_of_edge]
        keys, child = np.unique(child_key, return_inverse=True)
        layer.edge_pair, layer.edge_child, layer.edge_state, layer.edge_prob = pair_of_edge, child.ravel(), child_s, prob
        layer.pair_start = pair_start
        nxt_s = keys // qprod
        rem = keys % qprod
        nxt_q = np.stack([(rem // qstride[j]) % radix[j] for j in range(n)], axis=1)
        layers.append(_Layer(s=nxt_s.astype(np.int64), q=nxt_q.astype(np.int64), key=keys.astype(np.int64)))
    return layers


@dataclass
class _Options:
    """Per node of one layer: for every option o, J^j (N, O, n), validity, and the plan behind it."""

    values: npt.NDArray[np.float64]  # (N, O, n)
    valid: npt.NDArray[np.bool_]  # (N, O)
    objective: npt.NDArray[np.float64]  # (N, O) the discounted welfare the planner maximizes
    pair: npt.NDArray[np.int64] | None = None  # (N, O) chosen pair index (node*|A| + a), −1 at t = H
    assign: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = field(default_factory=list)
    """per option o: (offsets (N + 1,), child options of the chosen pair's edges, node after node)"""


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
    gamma = float(config.discount)
    horizon = model.horizon
    num_a = model.num_joint_actions
    layers = _forward(model, rms, labels)
    reward = [top.reward for top in tops]  # (S, Q_j)
    dev_best = [best_deviation_values(top, model.action_sizes) for top in tops]  # (H, S, A, Q_j)
    binding = [j for j in range(n) if _can_bind(layers, dev_best[j], j, num_a, m)]
    targets: list[tuple[int, float] | None] = [None] + [(j, w) for j in binding for w in config.levels]
    num_o = len(targets)
    # t = H: the last reward only
    last = layers[horizon]
    r_h = np.stack([reward[j][last.s, last.q[:, j]] for j in range(n)], axis=1).astype(np.float64)
    values = np.repeat(r_h[:, None, :], num_o, axis=1)
    valid = np.ones((len(last.s), num_o), dtype=bool)
    for o, tgt in enumerate(targets):
        if tgt is not None:
            valid[:, o] = r_h[:, tgt[0]] >= tgt[1] - _TOL
    options: list[_Options] = [None] * (horizon + 1)  # type: ignore[list-item]
    options[horizon] = _Options(values=values, valid=valid, objective=np.repeat(r_h.sum(axis=1)[:, None], num_o, axis=1))
    stats = {
        "nodes": int(sum(len(layer.s) for layer in layers)), "edges": 0, "infeasible_pairs": 0,
        "binding_agents": [str(agents[j]) for j in binding], "options": num_o,
    }
    for t in range(horizon - 1, -1, -1):
        layer = layers[t]
        child = options[t + 1]
        stats["edges"] += int(len(layer.edge_pair))
        options[t] = _backup(layer, child, t, n, num_a, reward, dev_best, targets, m, gamma, config, stats)
        if on_progress is not None:
            on_progress("planning", horizon - t, horizon)
    return _extract(model, agents, layers, options, targets, config, stats)


def _can_bind(layers: Sequence[_Layer], dev_best: npt.NDArray[np.float64], j: int, num_a: int, m: float) -> bool:
    """Whether A^j_t(s, a, q_j) > margin at some node of some layer (else j never needs promises)."""
    for t, layer in enumerate(layers[:-1]):
        if np.any(dev_best[t][layer.s, :, layer.q[:, j]] > m):
            return True
    return False


def _backup(
    layer: _Layer,
    child: _Options,
    t: int,
    n: int,
    num_a: int,
    reward: Sequence[npt.NDArray[np.int64]],
    dev_best: Sequence[npt.NDArray[np.float64]],
    targets: Sequence[tuple[int, float] | None],
    m: float,
    gamma: float,
    config: PlannerConfig,
    stats: dict[str, Any],
) -> _Options:
    """Options of layer t from the options of layer t + 1 (one vectorized pass per target)."""
    num_n = len(layer.s)
    num_p = num_n * num_a
    num_o = len(targets)
    ep, ec, pr = layer.edge_pair, layer.edge_child, layer.edge_prob
    assert ep is not None and ec is not None and pr is not None
    r = np.stack([reward[j][layer.s, layer.q[:, j]] for j in range(n)], axis=1).astype(np.float64)  # (N, n)
    node_of_pair = np.arange(num_p) // num_a
    act_of_pair = np.arange(num_p) % num_a
    # incentive thresholds on E[J^j_{t+1}]: A^j_t(x, a) − m
    theta_inc = np.stack(
        [dev_best[j][t, layer.s[node_of_pair], act_of_pair, layer.q[node_of_pair, j]] for j in range(n)], axis=1
    ) - m  # (P, n)
    valid_e0 = child.valid[ec, 0]  # option 0 of every child (if invalid, the child is infeasible)
    cval0 = child.values[ec, 0, :]  # (E, n)
    pair_ok = np.bincount(ep, weights=(~valid_e0).astype(np.float64), minlength=num_p) == 0
    e0 = np.stack([np.bincount(ep, weights=pr * cval0[:, j], minlength=num_p) for j in range(n)], axis=1)  # (P, n)
    w0 = np.bincount(ep, weights=pr * np.where(valid_e0, child.objective[ec, 0], 0.0), minlength=num_p)
    # the most E[J^j_{t+1}] any assignment of child options can give (pairs beyond it are hopeless)
    cmax = np.where(child.valid[:, :, None], child.values, -np.inf).max(axis=1)  # (N', n)
    upper = np.stack([np.bincount(ep, weights=pr * cmax[ec, j], minlength=num_p) for j in range(n)], axis=1)
    # thresholds per (pair, target): the incentive constraints, and the target's promise
    theta = np.repeat(theta_inc[:, None, :], num_o, axis=1)  # (P, O, n)
    for o, tgt in enumerate(targets):
        if tgt is not None:
            j, w = tgt
            theta[:, o, j] = np.maximum(theta[:, o, j], w - r[node_of_pair, j] - _TOL)
    deficit = theta - e0[:, None, :]
    feasible = pair_ok[:, None] & np.all(deficit <= 0.0, axis=2)  # (P, O)
    welfare = np.where(feasible, w0[:, None], -np.inf)
    asg = np.zeros((len(ep), num_o), dtype=np.int16)
    bad_p, bad_o = np.nonzero(pair_ok[:, None] & ~feasible & np.all(theta <= upper[:, None, :] + 1e-12, axis=2))
    if len(bad_p):
        stats["infeasible_pairs"] += int(len(bad_p))
        loss, item, edge, opt = _repair(bad_p, deficit[bad_p, bad_o], layer, child, config)
        ok = np.isfinite(loss)
        welfare[bad_p[ok], bad_o[ok]] = w0[bad_p[ok]] - loss[ok]
        asg[edge, bad_o[item]] = opt
    # the best action per (node, target) (ties: the lowest joint-action index)
    wel_na = gamma * welfare.reshape(num_n, num_a, num_o) + r.sum(axis=1)[:, None, None]
    best = wel_na.max(axis=1)  # (N, O)
    ok_node = np.isfinite(best)
    choose = np.argmax(wel_na >= best[:, None, :] - 1e-12, axis=1)  # (N, O)
    pairs = np.arange(num_n)[:, None] * num_a + choose  # (N, O)
    # values of the chosen plans: the chosen pair's edges with their assigned options
    flat_p = pairs.ravel()
    lo, hi = layer.pair_start[flat_p], layer.pair_start[flat_p + 1]
    lens = np.where(ok_node.ravel(), hi - lo, 0)
    owner = np.repeat(np.arange(num_n * num_o), lens)
    edges = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens) + np.repeat(lo, lens)
    o_of = owner % num_o
    opts = asg[edges, o_of].astype(np.int64)
    contrib = pr[edges, None] * child.values[ec[edges], opts, :]
    sums = np.stack([np.bincount(owner, weights=contrib[:, j], minlength=num_n * num_o) for j in range(n)], axis=1)
    out_values = r[:, None, :] + sums.reshape(num_n, num_o, n)
    out_valid = ok_node.copy()
    for o, tgt in enumerate(targets):
        if tgt is not None:
            out_valid[:, o] &= out_values[:, o, tgt[0]] >= tgt[1] - 1e-6
    out_obj = np.where(ok_node, best, -np.inf)
    out_pair = np.where(ok_node, pairs, -1)
    # per target: offsets of each node's edges (node order) and their options
    assigns: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = []
    node_of_owner = owner // num_o
    for o in range(num_o):
        sel = o_of == o
        counts = np.bincount(node_of_owner[sel], minlength=num_n)
        assigns.append((np.concatenate([[0], np.cumsum(counts)]), opts[sel]))
    return _Options(values=out_values, valid=out_valid, objective=out_obj, pair=out_pair, assign=assigns)


def _repair(
    bad: npt.NDArray[np.int64],
    need: npt.NDArray[np.float64],
    layer: _Layer,
    child: _Options,
    config: PlannerConfig,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Close the deficits ``need`` (B, n) of infeasible pairs ``bad`` (B,) by reassigning child options.

    Returns the welfare lost per item (inf where not repaired) and the (item, edge, option)
    reassignments of the repaired items (edges not listed keep option 0).
    """
    starts = layer.pair_start
    assert starts is not None
    lo, hi = starts[bad], starts[bad + 1]
    lens = hi - lo
    owner = np.repeat(np.arange(len(bad)), lens)  # bad-pair position of each edge
    edges = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens) + np.repeat(lo, lens)
    ec, pr = layer.edge_child[edges], layer.edge_prob[edges]
    cv = child.values[ec]  # (Eb, O, n)
    cw = np.where(child.valid[ec], child.objective[ec], -np.inf)  # (Eb, O)
    dv = (cv - cv[:, :1, :]) * pr[:, None, None]  # gains of each option over option 0
    with np.errstate(invalid="ignore"):
        dl = (cw[:, :1] - cw) * pr[:, None]  # welfare lost; +inf where invalid
    dl = np.where(np.isfinite(dl), dl, np.inf)
    num_b = len(bad)
    # (a) one swap that closes every deficit at the least welfare
    closes = np.all(dv >= need[owner][:, None, :] - 1e-15, axis=2) & np.isfinite(dl)
    single = np.where(closes, dl, np.inf)
    e_best = single.min(axis=1)
    e_arg = single.argmin(axis=1)
    best_single = np.full(num_b, np.inf)
    np.minimum.at(best_single, owner, e_best)
    # (b) greedy rounds over the current assignment
    cur = np.zeros(len(edges), dtype=np.int64)
    rem = need.copy()
    lost = np.zeros(num_b)
    ar = np.arange(len(edges))
    for _ in range(config.swap_rounds):
        active = np.any(rem > 1e-15, axis=1)
        if not active.any():
            break
        cur_v = dv[ar, cur]  # (Eb, n)
        cur_l = dl[ar, cur]
        gain = dv - cur_v[:, None, :]  # (Eb, O, n)
        pos_need = np.maximum(rem[owner], 0.0)[:, None, :]
        new_rem = rem[owner][:, None, :] - gain
        reduction = pos_need.sum(axis=2) - np.maximum(new_rem, 0.0).sum(axis=2)
        extra = dl - cur_l[:, None]
        score = np.where((reduction > 1e-15) & np.isfinite(dl) & active[owner][:, None], reduction / (np.maximum(extra, 0.0) + 1e-9), -np.inf)
        e_score = score.max(axis=1)
        e_opt = score.argmax(axis=1)
        best_score = np.full(num_b, -np.inf)
        np.maximum.at(best_score, owner, e_score)
        winner = (e_score == best_score[owner]) & np.isfinite(e_score)
        # one edge per pair: the first winner
        first = np.full(num_b, -1)
        idx = np.nonzero(winner)[0]
        first_idx = idx[np.unique(owner[idx], return_index=True)[1]]
        first[owner[first_idx]] = first_idx
        chosen = first[first >= 0]
        if len(chosen) == 0:
            break
        b = owner[chosen]
        o_new = e_opt[chosen]
        rem[b] -= dv[chosen, o_new] - dv[chosen, cur[chosen]]
        lost[b] += dl[chosen, o_new] - dl[chosen, cur[chosen]]
        cur[chosen] = o_new
    greedy_ok = np.all(rem <= 1e-12, axis=1)
    greedy_loss = np.where(greedy_ok, lost, np.inf)
    use_single = best_single <= greedy_loss
    result = np.where(use_single, best_single, greedy_loss)
    # assignments
    asg_items: list[npt.NDArray[np.int64]] = []
    asg_edges: list[npt.NDArray[np.int64]] = []
    asg_opts: list[npt.NDArray[np.int64]] = []
    if np.any(use_single & np.isfinite(best_single)):
        sel = use_single & np.isfinite(best_single)
        # the edge achieving the single best for each selected pair (first one)
        cand = np.nonzero(sel[owner] & (e_best == best_single[owner]) & np.isfinite(e_best))[0]
        firsts = cand[np.unique(owner[cand], return_index=True)[1]]
        asg_items.append(owner[firsts])
        asg_edges.append(edges[firsts])
        asg_opts.append(e_arg[firsts])
    gsel = ~use_single & np.isfinite(greedy_loss)
    if np.any(gsel):
        ge = np.nonzero(gsel[owner] & (cur > 0))[0]
        asg_items.append(owner[ge])
        asg_edges.append(edges[ge])
        asg_opts.append(cur[ge])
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
    """Distinct root options as PlannedPolicy objects, best welfare first.

    Each plan also re-enters the DP where M̃ showed a successor (s', q⃗') of the node under *another*
    joint action but not under the planned one: should the real game produce it, the plan goes on
    with the best-welfare option of that node instead of falling back to the default action. M̃
    gives these successors probability 0 under the plan, so VERIFYNASH on M̃ is unaffected.
    """
    root = options[0]
    order = sorted(
        (o for o in range(len(targets)) if root.valid[0, o]),
        key=lambda o: (-round(float(root.values[0, o].sum()), 12), o),
    )
    out: list[PlannedCandidate] = []
    seen: set[tuple[float, ...]] = set()
    for o in order:
        key = tuple(np.round(root.values[0, o], 9).tolist())
        if key in seen:
            continue
        seen.add(key)
        nodes = _plan_nodes(model, layers, options, o)
        tgt = targets[o]
        desc = "best welfare" if tgt is None else f"best welfare with J[{agents[tgt[0]]}] ≥ {tgt[1]:g}"
        policy = PlannedPolicy(agents, model.joint_actions, nodes, default=0, description=desc)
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


def _plan_nodes(
    model: EmpiricalGame, layers: list[_Layer], options: list[_Options], root_option: int
) -> list[tuple[int, EnvState, int, dict[EnvState, int]]]:
    """The plan of one root option as nodes (t, s, action, {s' → node}), built layer by layer."""
    num_a = model.num_joint_actions
    horizon = model.horizon
    states = model.states
    # plan nodes of the current layer: DP node index and option
    cur_i = np.array([0], dtype=np.int64)
    cur_o = np.array([root_option], dtype=np.int64)
    first_id = 0
    nodes: list[tuple[int, EnvState, int, dict[EnvState, int]]] = []
    for t in range(horizon):
        layer = layers[t]
        opts_t = options[t]
        pairs = opts_t.pair[cur_i, cur_o]
        acts = pairs % num_a
        k = len(cur_i)
        if t + 1 == horizon:
            for x in range(k):
                nodes.append((t, states[int(layer.s[cur_i[x]])], int(acts[x]), {}))
            break
        # planned children: the chosen pair's edges with their assigned options
        pc_plan, pc_child, pc_opt, pc_state = [], [], [], []
        for o in np.unique(cur_o).tolist():
            sel = np.nonzero(cur_o == o)[0]
            offsets, assigned = opts_t.assign[o]
            for x in sel.tolist():
                i = int(cur_i[x])
                lo, hi = int(layer.pair_start[pairs[x]]), int(layer.pair_start[pairs[x] + 1])
                pc_plan.append(np.full(hi - lo, x))
                pc_child.append(layer.edge_child[lo:hi])
                pc_state.append(layer.edge_state[lo:hi])
                pc_opt.append(assigned[offsets[i] : offsets[i + 1]])
        plan_x = np.concatenate(pc_plan)
        child = np.concatenate(pc_child)
        state = np.concatenate(pc_state)
        copt = np.concatenate(pc_opt).astype(np.int64)
        # re-entry: children of the node under any joint action, not produced by the planned one
        node_lo = layer.pair_start[cur_i * num_a]
        node_hi = layer.pair_start[cur_i * num_a + num_a]
        lens = node_hi - node_lo
        rx = np.repeat(np.arange(k), lens)
        re = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens) + np.repeat(node_lo, lens)
        r_child, r_state = layer.edge_child[re], layer.edge_state[re]
        planned_key = plan_x * (len(layers[t + 1].s) + 1) + child
        r_key = rx * (len(layers[t + 1].s) + 1) + r_child
        fresh = ~np.isin(r_key, planned_key) & options[t + 1].valid[r_child, 0]
        _, first = np.unique(r_key[fresh], return_index=True)
        rx, r_child, r_state = rx[fresh][first], r_child[fresh][first], r_state[fresh][first]
        plan_x = np.concatenate([plan_x, rx])
        child = np.concatenate([child, r_child])
        state = np.concatenate([state, r_state])
        copt = np.concatenate([copt, np.zeros(len(rx), dtype=np.int64)])
        # next layer's plan nodes: unique (child, option)
        code = child * len(options[t + 1].valid[0]) + copt
        uniq, inv = np.unique(code, return_inverse=True)
        next_first = first_id + k
        target_ids = next_first + inv.ravel()
        succ: list[dict[EnvState, int]] = [{} for _ in range(k)]
        for x, s2, nid in zip(plan_x.tolist(), state.tolist(), target_ids.tolist()):
            succ[x][states[s2]] = nid
        for x in range(k):
            nodes.append((t, states[int(layer.s[cur_i[x]])], int(acts[x]), succ[x]))
        num_o = len(options[t + 1].valid[0])
        cur_i, cur_o = uniq // num_o, uniq % num_o
        first_id = next_first
    return nodes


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
