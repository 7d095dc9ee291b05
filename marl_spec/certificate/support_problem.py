"""The robust DP's graph of π ⋈ τ, listed from what VERIFYNASH already holds (Alg. 6, Thm. 6.8).

``certificate.robust_dp.RobustProblem.build`` finds the nodes (s, m) of any joint policy by a
forward pass that asks the policy for every row's next memories: one Python call per (node, joint
action). For π ⋈ τ the graph is known in advance:

- while nobody has deviated, π ⋈ τ walks π's support graph in M̃ (``nash.punishment.SupportGraph``:
  nodes (t, s, m, q⃗), σ's joint action, successors); the cells of C(s, a) are among a node's
  observed successors;
- once j has deviated, the coalition plays τ[j](t, s, q_j) (``PunisherValues.strategy``) and the
  memory holds (s, q_j) and the deviator only (the other agents' q's are lumped, as
  ``NashPolicy.lumped_next_memories`` does), so j's deviation lives on the ⊤ states (s, q_j).

``robust_problem_of`` lists these nodes and rows in array operations per step: at an on-policy node,
σ and every unilateral deviation; at a node after j's deviation, j's every action against each
joint action of τ[j]'s support. It differs from the generic pass only where no bound at the root
looks: it leaves out other agents' deviations after j's (agent k's deviation process never meets a
node where j deviated first), and it keeps the support nodes that only held-out draws reach. Rows
of j with the same pair and the same δ(q_j, s) lead to the same ⊤ nodes (s', δ(q_j, s)), wherever
they start (an on-policy node or a ⊤ one): they share one body (``RobustStep.row_body``), whose
entries are listed, and whose robust expectation is computed, once. The
bounds at the root are those of ``RobustProblem.build`` on PUNSTRAT's π ⋈ τ (``search.verify.nash_policy_of``;
the tests compare the two on random games).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..nash.punishment import PunishmentGames, SupportGraph
from ..policy import JointPolicy
from .confidence import ConfidenceSets
from .robust_dp import NodeTable, RobustProblem, RobustStep, compact_ids

__all__ = ["robust_problem_of"]


def robust_problem_of(
    support: SupportGraph, punishment: PunishmentGames, sets: ConfidenceSets, policy: JointPolicy
) -> RobustProblem:
    """The robust DP's nodes and rows of π ⋈ τ on the cells of ``sets``.

    Args:
        support: π's support graph in M̃ (``CandidateVerdict.support``).
        punishment: the punishment games on M̃ (τ[j] from their ``PunisherValues``).
        sets: the confidence sets of M̃'s pairs.
        policy: π ⋈ τ (``search.verify.nash_policy_of``); the nodes carry the reward-machine states its
            memories read.

    Raises:
        ValueError: a cell is no observed successor in ``support`` (``sets`` and ``support`` come from
            different models).
    """
    return _Lister(support, punishment, sets).problem(policy)


class _Rows(NamedTuple):
    """Rows of one step: node id, pair s·|A| + a, π's probability, kind (−1: σ's row; j: a row of j's
    actions), state s, q_j (of the kind's agent; 0 for σ) and the node's position in the support layer
    (−1 at a ⊤ node)."""

    node: npt.NDArray[np.int64]
    pair: npt.NDArray[np.int64]
    prob: npt.NDArray[np.float64]
    kind: npt.NDArray[np.int64]
    s: npt.NDArray[np.int64]
    q: npt.NDArray[np.int64]
    local: npt.NDArray[np.int64]

    @classmethod
    def joined(cls, parts: list[_Rows]) -> _Rows:
        return cls(*(np.concatenate(v) for v in zip(*parts)))


class _Bodies(NamedTuple):
    """Each row's body and each body's pair; σ's bodies first (one per σ row), then j's bodies in
    key order (agent, pair, q_j'), with their agent and q_j' = δ(q_j, s)."""

    row_body: npt.NDArray[np.int64]
    pair: npt.NDArray[np.int64]
    sigma: int
    kind: npt.NDArray[np.int64]
    q_next: npt.NDArray[np.int64]


class _Lister:
    """The nodes of π ⋈ τ as they are reached, step by step: the support's nodes layer by layer
    (ids ``base[t]`` + position), then the ⊤ nodes (j, s, q_j) the first time a step reaches them."""

    def __init__(self, support: SupportGraph, punishment: PunishmentGames, sets: ConfidenceSets) -> None:
        self.support, self.punishment, self.sets = support, punishment, sets
        model = punishment.model
        self.sizes = model.action_sizes
        self.num_s, self.num_a = model.num_states, model.num_joint_actions
        self.n_agents = len(self.sizes)
        self.strides = [int(np.prod(self.sizes[k + 1 :], dtype=np.int64)) for k in range(self.n_agents)]
        self.base = np.concatenate([[0], np.cumsum([len(x) for x in support.state])]).astype(np.int64)
        self.node_state: list[int] = np.concatenate(support.state).tolist()
        self.machine_parts = [np.concatenate(support.machine, axis=1)]  # (agents, nodes): the q⃗ each node has read
        self.num_q = [punisher.next_q.shape[0] for punisher in punishment.deviated_values]
        self.top_id = [np.full(self.num_s * nq, -1, dtype=np.int64) for nq in self.num_q]  # (s, q_j) → id, once reached
        self.offsets = [punisher.coalition_offsets(self.sizes) for punisher in punishment.deviated_values]

    def problem(self, policy: JointPolicy) -> RobustProblem:
        """Every step's rows and entries, and the nodes they reach."""
        model = self.punishment.model
        reached = [np.zeros(0, dtype=np.int64) for _ in self.punishment.deviated_values]  # ⊤ keys s·|Q_j| + q_j
        layers: list[npt.NDArray[np.int64]] = []
        steps: list[RobustStep] = []
        for t in range(model.horizon + 1):
            on_ids = self.base[t] + np.arange(len(self.support.state[t]), dtype=np.int64)
            top_ids = [self.top_id[j][reached[j]] for j in range(self.n_agents)]
            layers.append(np.sort(np.concatenate([on_ids, *top_ids])))
            if t == model.horizon:
                break
            step, reached = self._step(t, on_ids, reached)
            steps.append(step)
        graph = NodeTable(policy, self.node_state, np.concatenate(self.machine_parts, axis=1), int(self.base[0]))
        return RobustProblem(model, graph, layers, steps, model.horizon)

    def _step(
        self, t: int, on_ids: npt.NDArray[np.int64], reached: list[npt.NDArray[np.int64]]
    ) -> tuple[RobustStep, list[npt.NDArray[np.int64]]]:
        """Step t's rows (σ and every unilateral deviation at the support's nodes, j's actions at j's
        ⊤ nodes), their bodies and entries, and the ⊤ keys the step reaches."""
        parts = [self._on_policy_rows(t, on_ids)]
        parts += [self._deviator_rows(t, j, reached[j]) for j in range(self.n_agents) if len(reached[j])]
        rows = _Rows.joined(parts)
        bodies = self._bodies(rows)
        entry_body, cell, body_rest = self._body_cells(bodies)
        entry_node, reached = self._entry_nodes(t, rows, bodies, entry_body, self.sets.cells[cell])
        lens = np.bincount(entry_body, minlength=len(bodies.pair))
        ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        step = RobustStep(compact_ids(rows.node), rows.pair.astype(np.int64), rows.prob, ptr, compact_ids(entry_node),
                          compact_ids(cell), compact_ids(bodies.row_body), body_rest)
        return step, reached

    def _on_policy_rows(self, t: int, on_ids: npt.NDArray[np.int64]) -> _Rows:
        """At the support's nodes: σ's joint action, then per agent j its other actions (increasing)."""
        s, a, q = self.support.state[t], self.support.action[t], self.support.machine[t]
        cols = [a[:, None]]
        for n_j, stride in zip(self.sizes, self.strides):
            own = (a // stride) % n_j
            cols.append(a[:, None] + (np.arange(n_j)[None, :] - own[:, None]) * stride)
        cand = np.concatenate(cols, axis=1)
        kind = np.concatenate([[-1]] + [[j] * n_j for j, n_j in enumerate(self.sizes)])  # −1: σ; j: j's action
        keep = np.ones(cand.shape, dtype=bool)
        keep[:, 1:] = cand[:, 1:] != a[:, None]
        local = np.broadcast_to(np.arange(len(s))[:, None], cand.shape)[keep]
        joint = cand[keep]
        r_kind = np.broadcast_to(kind[None, :], cand.shape)[keep]
        return _Rows(on_ids[local], s[local] * self.num_a + joint, (r_kind == -1).astype(np.float64), r_kind, s[local],
                     np.where(r_kind >= 0, q[np.maximum(r_kind, 0), local], 0), local)

    def _deviator_rows(self, t: int, j: int, keys: npt.NDArray[np.int64]) -> _Rows:
        """At j's ⊤ nodes (keys s·|Q_j| + q_j): j's every action against each joint action of τ[j]'s
        support, τ's mass on j's first action (a node's coalition actions together, in τ's order)."""
        n_j, stride, num_q = self.sizes[j], self.strides[j], self.num_q[j]
        ts, tq = np.divmod(keys, num_q)
        pos, act, cp = self.punishment.deviated_values[j].play(t, ts, tq)
        cn, cs, cq, cb = self.top_id[j][keys][pos], ts[pos], tq[pos], self.offsets[j][act]
        order = np.argsort(cn, kind="stable")
        cn, cs, cq, cb, cp = cn[order], cs[order], cq[order], cb[order], cp[order]
        alt = np.arange(n_j)
        pair = (cs * self.num_a + cb)[:, None].repeat(n_j, axis=1).ravel() + np.tile(alt * stride, len(cn))
        return _Rows(np.repeat(cn, n_j), pair, (cp[:, None] * (alt[None, :] == 0)).ravel(), np.full(len(cn) * n_j, j),
                     np.repeat(cs, n_j), np.repeat(cq, n_j), np.full(len(cn) * n_j, -1))

    def _bodies(self, rows: _Rows) -> _Bodies:
        """A σ row's own body (its successors are support nodes); j's rows with the same pair and the
        same q_j' = δ(q_j, s) share one (their successors are the ⊤ nodes (s', q_j'))."""
        num_pairs = self.num_s * self.num_a
        sigma_rows = np.flatnonzero(rows.kind == -1)
        dev_rows = np.flatnonzero(rows.kind >= 0)
        q_next = np.zeros(len(rows.pair), dtype=np.int64)
        for j in range(self.n_agents):
            mine = dev_rows[rows.kind[dev_rows] == j]
            q_next[mine] = self.punishment.deviated_values[j].next_q[rows.q[mine], rows.s[mine]]
        width = max(self.num_q, default=1)
        body_key = (rows.kind[dev_rows] * num_pairs + rows.pair[dev_rows]) * width + q_next[dev_rows]
        keys, inverse = np.unique(body_key, return_inverse=True)
        row_body = np.empty(len(rows.pair), dtype=np.int64)
        row_body[sigma_rows] = np.arange(len(sigma_rows))
        row_body[dev_rows] = len(sigma_rows) + inverse.reshape(-1)
        kind_pair, body_q = np.divmod(keys, width)
        body_kind, dev_pair = np.divmod(kind_pair, num_pairs)
        return _Bodies(row_body, np.concatenate([rows.pair[sigma_rows], dev_pair]), len(sigma_rows), body_kind, body_q)

    def _body_cells(
        self, bodies: _Bodies
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64] | None]:
        """Each body's cells (body, cell index), and what σ bodies leave out: a composed cell
        (``ConfidenceSets.observed``) is no successor in π's support graph, so a σ body's composed
        cells join its rest cell (their bounds and frequencies added, ``RobustStep.body_rest``)."""
        sets = self.sets
        entry_body, cell = sets.cells_of(bodies.pair)
        if sets.observed is None:
            return entry_body, cell, None
        drop = (entry_body < bodies.sigma) & ~sets.observed[cell]
        if not drop.any():
            return entry_body, cell, None
        body_rest = np.zeros((len(bodies.pair), 3))
        freq = sets.freq if sets.freq is not None else np.zeros(len(sets.cells))
        for k, per_cell in enumerate((sets.lower, sets.upper, freq)):
            body_rest[:, k] = np.bincount(entry_body[drop], weights=per_cell[cell[drop]], minlength=len(bodies.pair))
        return entry_body[~drop], cell[~drop], body_rest

    def _entry_nodes(
        self, t: int, rows: _Rows, bodies: _Bodies, entry_body: npt.NDArray[np.int64], succ: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.int64], list[npt.NDArray[np.int64]]]:
        """The node each entry (a body's cell, successor ``succ``) leads to, and the ⊤ keys reached."""
        entry_node = np.empty(len(succ), dtype=np.int64)
        sigma = entry_body < bodies.sigma
        if sigma.any():
            sigma_rows = np.flatnonzero(rows.kind == -1)
            entry_node[sigma] = self._support_successors(t, rows.local[sigma_rows[entry_body[sigma]]], succ[sigma])
        reached = []
        dev_body = entry_body[~sigma] - bodies.sigma  # (bodies in key order: by agent first)
        dev_succ = succ[~sigma]
        dev_kind = bodies.kind[dev_body]
        dev_nodes = np.empty(len(dev_body), dtype=np.int64)
        for j in range(self.n_agents):
            mine = dev_kind == j
            if not mine.any():
                reached.append(np.zeros(0, dtype=np.int64))
                continue
            q2 = bodies.q_next[dev_body[mine]]
            dev_nodes[mine] = self._top_nodes(j, dev_succ[mine], q2)
            reached.append(self._distinct(j, dev_succ[mine] * self.num_q[j] + q2))
        entry_node[~sigma] = dev_nodes
        return entry_node, reached

    def _support_successors(
        self, t: int, local: npt.NDArray[np.int64], succ: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.int64]:
        """The support node at t + 1 of state ``succ`` after the support node ``local`` at t.

        Raises:
            ValueError: some ``succ`` is no successor of its node in the support graph.
        """
        num_s = self.num_s
        src, tgt = self.support.source[t], self.support.target[t]
        edge_key = src * num_s + self.support.state[t + 1][tgt]
        order = np.argsort(edge_key, kind="stable")
        want = local * num_s + succ
        pos = np.minimum(np.searchsorted(edge_key[order], want), max(len(order) - 1, 0))
        if len(order) == 0 or not np.array_equal(edge_key[order][pos], want):
            raise ValueError("a cell of C is no successor in π's support graph: the sets and the support graph "
                             "were built on different models")
        return self.base[t + 1] + tgt[order][pos]

    def _distinct(self, j: int, key: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """``np.unique(key)`` for keys s·|Q_j| + q_j, by marking them (no sort)."""
        seen = np.zeros(self.num_s * self.num_q[j], dtype=bool)
        seen[key] = True
        return np.flatnonzero(seen)

    def _top_nodes(self, j: int, s: npt.NDArray[np.int64], q: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """The ids of j's ⊤ nodes (s, q_j), new ones listed (after j's deviation only q_j is kept)."""
        key = s * self.num_q[j] + q
        ids = self.top_id[j]
        new = self._distinct(j, key[ids[key] < 0])
        if len(new):
            ids[new] = np.arange(len(self.node_state), len(self.node_state) + len(new))
            ns, nq = np.divmod(new, self.num_q[j])
            self.node_state.extend(ns.tolist())
            lumped = np.zeros((self.n_agents, len(new)), dtype=np.int64)
            lumped[j] = nq
            self.machine_parts.append(lumped)
        return ids[key]
