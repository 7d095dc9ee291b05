"""The backward step of the planner: the options of layer t from those of layer t + 1.

Each node keeps several *options*: the best welfare, and the best welfare subject to a promise
J^j(x) ≥ w for a few levels w per agent whose constraint can bind. A parent action's children
are assigned options so that E[J^j_{t+1}] ≥ max(θ^j_t(x, a), w − r^j) for every j; the pairs
that miss this with option 0 on every child go to the knapsack (``knapsack.repair``). A child
keeps its option 0 unless the knapsack swapped it, so a chosen plan is its joint action and its
few *exceptions* (successor → option); options whose plans coincide are merged (``canonical``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .config import TOLERANCE, PlannerConfig
from .knapsack import repair, rows_all
from .reachability import Layer

__all__ = ["Backup", "Options", "last_options"]


@dataclass
class Options:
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



def last_options(
    last: Layer, reward: Sequence[npt.NDArray[np.int64]], targets: Sequence[tuple[int, float] | None]
) -> Options:
    """The options of layer H: the last reward r^j only, so every option of a node is the same (empty)
    plan, valid where it keeps the option's promise r^j ≥ w."""
    n, num_o = len(reward), len(targets)
    r_h = np.stack([reward[j][last.s, last.q[:, j]] for j in range(n)], axis=1).astype(np.float64)
    valid = np.ones((len(last.s), num_o), dtype=bool)
    for o, tgt in enumerate(targets):
        if tgt is not None:
            valid[:, o] = r_h[:, tgt[0]] >= tgt[1] - TOLERANCE
    values_h = np.repeat(r_h[:, None, :], num_o, axis=1)
    return Options(
        values=values_h, low=values_h, valid=valid,
        objective=np.repeat(r_h.sum(axis=1)[:, None], num_o, axis=1), canon=np.where(valid, 0, -1),
    )


@dataclass
class Backup:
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
            return np.searchsorted(self.sorted_levels - values[0] - TOLERANCE, x, side="right")
        for v in values.tolist():
            sel = r == v
            out[sel] = np.searchsorted(self.sorted_levels - v - TOLERANCE, x[sel], side="right")
        return out

    def _pessimistic(
        self, trans: sp.csr_matrix, layer: Layer, v: npt.NDArray[np.float64], lam: npt.NDArray[np.float64],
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
        self, layer: Layer, child: Options, trans: sp.csr_matrix, theta: npt.NDArray[np.float64],
        theta_p: npt.NDArray[np.float64] | None,
    ) -> Options:
        """The options of ``layer`` (t) from those of its children ``child`` (t + 1), ``trans`` the
        pair → child matrix, ``theta`` the thresholds θ^j_t per pair and ``theta_p`` the pessimistic
        ones (None: β = 0). With β > 0 the constraints are kept on the pessimistic values first and,
        at nodes where no plan keeps them, on M̃ as estimated."""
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
        best_child = _best_valid(child.values, child.valid)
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
        return Options(
            values=out.values, low=out.low, valid=out.valid, objective=np.where(out.ok, out.best, -np.inf),
            action=action, canon=canon, exc_owner=out.exc_owner, exc_child=out.exc_child, exc_option=out.exc_option,
        )

    def _choose(
        self, step: _Step, nodes: npt.NDArray[np.int64], expect: npt.NDArray[np.float64],
        upper: npt.NDArray[np.float64], basis: npt.NDArray[np.float64], scale: npt.NDArray[np.float64],
    ) -> _Choice:
        """The best action per (node, option) of ``nodes`` when the constraints and promises are kept on
        ``expect`` (per pair, with option 0 on every child; ``upper`` the most any assignment gives),
        the knapsack swapping child options of ``basis`` (moving ``expect`` by ``scale`` · p · change)."""
        child, num_a, num_o = step.child, self.num_a, len(self.targets)
        assert child.values is not None and child.low is not None and child.canon is not None
        pairs = _Pairs.of(step, nodes, expect, upper, num_a)
        count, count_up = self._promise_counts(step.r, pairs)
        bad_p, bad_o = self._to_repair(pairs, count, count_up)
        item = edge = opt = np.zeros(0, dtype=np.int64)
        repaired: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]
        repaired = (item, item, np.zeros(0))
        if len(bad_p):
            item, edge, opt, repaired = self._repair(step, pairs, bad_p, bad_o, basis, scale)
        best, choose = self._best_actions(pairs, count, repaired, len(nodes))
        ok_node = np.isfinite(best)
        # the chosen plans' values: option 0 on every child, plus the swaps of repaired pairs
        chosen = nodes[:, None] * num_a + choose  # global chosen pairs
        rn = step.r[nodes]
        values = rn[:, None, :] + step.e0[chosen]  # (M, O, n)
        low = values if step.pe0 is step.e0 else rn[:, None, :] + step.pe0[chosen]
        exceptions = (np.zeros(0, dtype=np.int64),) * 3
        if len(item):
            swapped = ok_node[bad_p[item] // num_a, bad_o[item]] & (
                choose[bad_p[item] // num_a, bad_o[item]] == bad_p[item] % num_a
            )
            exceptions = self._exceptions(step, pairs, bad_p[item][swapped], bad_o[item][swapped], edge[swapped],
                                          opt[swapped], values, low)
        valid = self._promised(ok_node, low if basis is child.low else values)
        return _Choice(values, low, valid, ok_node, best, choose, *exceptions)

    def _promise_counts(
        self, r: npt.NDArray[np.float64], pairs: _Pairs
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Per binding agent and pair, the promise levels met with option 0 on every child (``count``)
        and with the best child options (``count_up``), shape (binding agents, P)."""
        num_p, nb = len(pairs.pairs), len(self.binding)
        count = np.zeros((nb, num_p), dtype=np.int64)
        count_up = np.zeros((nb, num_p), dtype=np.int64)
        for b, j in enumerate(self.binding):
            rj = r[pairs.node_of_pair, j]
            distinct = np.unique(r[pairs.nodes, j])  # those of rj: each node's reward, once per joint action
            count[b] = self._counts(pairs.expect[:, j], rj, distinct)
            count_up[b] = self._counts(pairs.upper[:, j] + 1e-12, rj, distinct)
        return count, count_up

    def _best_actions(
        self, pairs: _Pairs, count: npt.NDArray[np.int64],
        repaired: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]], num_m: int,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        """Per node and option (M, O): the best welfare over the node's actions and the first action that
        attains it within 1e-12 (−∞ and action 0 where none is feasible). A pair's welfare for an option is
        r + γ Ê[objective] where it keeps the constraints and the option's promise with option 0 on every
        child, the knapsack's where ``repaired`` lists (option, local pair, welfare), else −∞; each option's
        welfare is made, written and reduced on its own (one array of |P| at a time)."""
        num_o, num_a = len(self.targets), self.num_a
        kept = self.gamma * np.where(pairs.ok, pairs.pw0, -np.inf) + pairs.rsum
        kept = np.where(pairs.ok, kept, -np.inf)
        rep_o, rep_p, rep_v = repaired
        best = np.empty((num_m, num_o))
        choose = np.empty((num_m, num_o), dtype=np.int64)
        for o in range(num_o):
            if o == 0:
                welfare = kept.copy()
            else:
                welfare = np.where(count[self.opt_agent[o - 1]] > self.opt_rank[o - 1], kept, -np.inf)
            mine = rep_o == o
            welfare[rep_p[mine]] = rep_v[mine]
            per_node = welfare.reshape(num_m, num_a)
            best[:, o] = top = per_node.max(axis=1)
            choose[:, o] = np.argmax(per_node >= top[:, None] - 1e-12, axis=1)
        return best, choose

    def _to_repair(
        self, pairs: _Pairs, count: npt.NDArray[np.int64], count_up: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """The (pair, option) to repair: not feasible with option 0 on every child but not hopeless
        (local pair positions); a promise level is hopeless where the best child options miss it."""
        num_p = len(pairs.pairs)
        bad_p = [np.nonzero(pairs.hope & ~pairs.ok)[0]]
        bad_o = [np.zeros(len(bad_p[0]), dtype=np.int64)]
        for b in range(len(self.binding)):
            lo = np.where(pairs.ok, count[b], 0)
            hi = np.where(pairs.hope, count_up[b], 0)
            reps = np.maximum(hi - lo, 0)
            p = np.repeat(np.arange(num_p), reps)
            pos = np.arange(len(p)) - np.repeat(np.cumsum(reps) - reps, reps) + np.repeat(lo, reps)
            bad_p.append(p)
            bad_o.append(self.option_at[b, pos])
        return np.concatenate(bad_p), np.concatenate(bad_o)

    def _repair(
        self, step: _Step, pairs: _Pairs, bad_p: npt.NDArray[np.int64], bad_o: npt.NDArray[np.int64],
        basis: npt.NDArray[np.float64], scale: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64],
               tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]]:
        """The knapsack on the (pair, option) ``bad_p``, ``bad_o``: their deficits max(θ^j, w − r^j) − Ê[J^j].
        Returns the swaps (item, edge, option) and the repaired (option, pair, welfare)."""
        self.stats["infeasible_pairs"] += len(bad_p)
        theta, ex = pairs.theta, pairs.expect
        need = theta[bad_p] - ex[bad_p]
        k = np.nonzero(bad_o > 0)[0]
        jb = np.asarray(self.binding, dtype=np.int64)[self.opt_agent[bad_o[k] - 1]]
        tw = np.asarray([tgt[1] for tgt in self.targets[1:]], dtype=np.float64)  # type: ignore[index]
        promise = tw[bad_o[k] - 1] - step.r[pairs.node_of_pair[bad_p[k]], jb] - TOLERANCE
        need[k, jb] = np.maximum(theta[bad_p[k], jb], promise) - ex[bad_p[k], jb]
        glob = pairs.pairs[bad_p]
        loss, item, edge, opt = repair(glob, need, step.trans, step.child, self.config, basis, scale[glob],
                                       1.0 - step.lam_objective[glob])
        ok = np.isfinite(loss)
        value = self.gamma * (pairs.pw0[bad_p[ok]] - loss[ok]) + pairs.rsum[bad_p[ok]]
        return item, edge, opt, (bad_o[ok], bad_p[ok], value)

    def _exceptions(
        self, step: _Step, pairs: _Pairs, loc_p: npt.NDArray[np.int64], own_o: npt.NDArray[np.int64],
        edge: npt.NDArray[np.int64], opt: npt.NDArray[np.int64], values: npt.NDArray[np.float64],
        low: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """The swaps of the chosen repaired plans (local pair ``loc_p``, option ``own_o``; child option
        ``opt`` on the entry ``edge``): their gains added to ``values`` and ``low`` (in place), and the
        exceptions (global owner node · O + option, child, canonical child option), sorted."""
        child, trans, n, num_o = step.child, step.trans, self.n, len(self.targets)
        assert child.values is not None and child.low is not None and child.canon is not None
        num_n = len(pairs.nodes)
        loc_n = loc_p // self.num_a
        gp = pairs.pairs[loc_p]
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
        owner = pairs.nodes[loc_n[keep]] * num_o + own_o[keep]  # global owner
        order = np.lexsort((exc_child[keep], owner))
        return owner[order], exc_child[keep][order], copt[keep][order]

    def _promised(self, ok_node: npt.NDArray[np.bool_], kept: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """Which chosen plans exist: a best action, and the option's promise J^j ≥ w kept on ``kept``."""
        valid = ok_node.copy()
        for o, tgt in enumerate(self.targets):
            if tgt is not None:
                valid[:, o] &= kept[:, o, tgt[0]] >= tgt[1] - 1e-6
        return valid


@dataclass(frozen=True)
class _Pairs:
    """The (node, joint action) pairs of the nodes a choice is made for, at local positions."""

    nodes: npt.NDArray[np.int64]  # (M,) the nodes
    pairs: npt.NDArray[np.int64]  # (P,) their global pair indices
    node_of_pair: npt.NDArray[np.int64]  # (P,) the global node of each pair
    theta: npt.NDArray[np.float64]  # (P, n) the thresholds
    expect: npt.NDArray[np.float64]  # (P, n) what the constraints are kept on, option 0 on every child
    upper: npt.NDArray[np.float64]  # (P, n) the most any assignment gives
    ok: npt.NDArray[np.bool_]  # (P,) every constraint kept with option 0 on every child
    hope: npt.NDArray[np.bool_]  # (P,) every constraint within reach of the best assignment
    rsum: npt.NDArray[np.float64]  # (P,) Σ_j r^j of the pair's node
    pw0: npt.NDArray[np.float64]  # (P,) Ê of the objective, option 0 on every child

    @classmethod
    def of(
        cls, step: _Step, nodes: npt.NDArray[np.int64], expect: npt.NDArray[np.float64],
        upper: npt.NDArray[np.float64], num_a: int,
    ) -> _Pairs:
        """The pairs of ``nodes``, with the thresholds and expectations at their positions."""
        pairs = (nodes[:, None] * num_a + np.arange(num_a)[None, :]).ravel()  # global pair indices

        def at(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
            # the pairs of ``nodes``: every pair when they are all the layer's nodes (read only, no copy)
            return a if len(nodes) == len(step.r) else a[pairs]

        node_of_pair, theta, ex, up = at(step.node_of_pair), at(step.theta), at(expect), at(upper)
        pair_ok = at(step.pair_ok)
        return cls(
            nodes=nodes, pairs=pairs, node_of_pair=node_of_pair, theta=theta, expect=ex, upper=up,
            ok=pair_ok & rows_all(theta <= ex), hope=pair_ok & rows_all(theta <= up + 1e-12),
            rsum=step.r.sum(axis=1)[node_of_pair], pw0=at(step.pw0),
        )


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
    child: Options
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


def _best_valid(values: npt.NDArray[np.float64], valid: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
    """Per node and agent, the most J^j any valid option gives (−∞: none), ``values`` (N, O, n) and
    ``valid`` (N, O): the maximum over the options taken one option at a time (a reduction along the
    short middle axis costs more)."""
    best = np.where(valid[:, 0, None], values[:, 0, :], -np.inf)
    for o in range(1, values.shape[1]):
        np.maximum(best, np.where(valid[:, o, None], values[:, o, :], -np.inf), out=best)
    return best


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
