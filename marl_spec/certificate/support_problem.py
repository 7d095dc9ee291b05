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
    model = punishment.model
    horizon, sizes = model.horizon, model.action_sizes
    num_s, num_a = model.num_states, model.num_joint_actions
    n_agents = len(sizes)
    strides = [int(np.prod(sizes[k + 1 :], dtype=np.int64)) for k in range(n_agents)]
    # node ids: the support's nodes layer by layer, then the ⊤ nodes (j, s, q_j) as they are reached
    base = np.concatenate([[0], np.cumsum([len(x) for x in support.state])]).astype(np.int64)
    node_state: list[int] = np.concatenate(support.state).tolist()
    machine_parts = [np.concatenate(support.machine, axis=1)]  # (agents, nodes): the q⃗ each node has read
    num_q = [punisher.next_q.shape[0] for punisher in punishment.deviated_values]
    top_id = [np.full(num_s * nq, -1, dtype=np.int64) for nq in num_q]  # (s, q_j) → node id, once reached
    offsets = [punisher.coalition_offsets(sizes) for punisher in punishment.deviated_values]

    def distinct(j: int, key: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """``np.unique(key)`` for keys s·|Q_j| + q_j, by marking them (no sort)."""
        seen = np.zeros(num_s * num_q[j], dtype=bool)
        seen[key] = True
        return np.flatnonzero(seen)

    def top_nodes(j: int, s: npt.NDArray[np.int64], q: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        key = s * num_q[j] + q
        ids = top_id[j]
        new = distinct(j, key[ids[key] < 0])
        if len(new):
            ids[new] = np.arange(len(node_state), len(node_state) + len(new))
            ns, nq = np.divmod(new, num_q[j])
            node_state.extend(ns.tolist())
            lumped = np.zeros((n_agents, len(new)), dtype=np.int64)  # after j's deviation only q_j is kept
            lumped[j] = nq
            machine_parts.append(lumped)
        return ids[key]

    # ⊤ keys s·|Q_j| + q_j at the current step
    reached = [np.zeros(0, dtype=np.int64) for _ in punishment.deviated_values]
    layers: list[npt.NDArray[np.int64]] = []
    steps: list[RobustStep] = []
    for t in range(horizon + 1):
        on_ids = base[t] + np.arange(len(support.state[t]), dtype=np.int64)
        top_ids = [top_id[j][reached[j]] for j in range(n_agents)]
        layers.append(np.sort(np.concatenate([on_ids, *top_ids])))
        if t == horizon:
            break
        s, a, q = support.state[t], support.action[t], support.machine[t]
        n_on = len(s)
        # on-policy rows: σ, then per agent j its other actions (increasing)
        cols = [a[:, None]]
        for j, (n_j, stride) in enumerate(zip(sizes, strides)):
            own = (a // stride) % n_j
            cols.append(a[:, None] + (np.arange(n_j)[None, :] - own[:, None]) * stride)
        cand = np.concatenate(cols, axis=1)
        kind = np.concatenate([[-1]] + [[j] * n_j for j, n_j in enumerate(sizes)])  # −1: σ; j: j's action
        keep = np.ones(cand.shape, dtype=bool)
        keep[:, 1:] = cand[:, 1:] != a[:, None]
        r_node_local = np.broadcast_to(np.arange(n_on)[:, None], cand.shape)[keep]
        r_joint = cand[keep]
        r_kind = np.broadcast_to(kind[None, :], cand.shape)[keep]
        parts_node = [on_ids[r_node_local]]
        parts_pair = [s[r_node_local] * num_a + r_joint]
        parts_prob = [(r_kind == -1).astype(np.float64)]
        parts_kind = [r_kind]
        parts_s = [s[r_node_local]]
        parts_q = [np.where(r_kind >= 0, q[np.maximum(r_kind, 0), r_node_local], 0)]
        parts_local = [r_node_local]
        # ⊤ rows of each deviator j: its every action against τ[j]'s support, τ's mass on its first action
        for j, (n_j, stride, punisher) in enumerate(zip(sizes, strides, punishment.deviated_values)):
            keys = reached[j]
            if len(keys) == 0:
                continue
            ts, tq = np.divmod(keys, num_q[j])
            pos, act, cp = punisher.play(t, ts, tq)
            cn, cs, cq, cb = top_id[j][keys][pos], ts[pos], tq[pos], offsets[j][act]
            order = np.argsort(cn, kind="stable")  # a node's coalition actions together, in τ's order
            cn, cs, cq, cb, cp = cn[order], cs[order], cq[order], cb[order], cp[order]
            alt = np.arange(n_j)
            parts_node.append(np.repeat(cn, n_j))
            parts_pair.append((cs * num_a + cb)[:, None].repeat(n_j, axis=1).ravel() + np.tile(alt * stride, len(cn)))
            parts_prob.append((cp[:, None] * (alt[None, :] == 0)).ravel())
            parts_kind.append(np.full(len(cn) * n_j, j))
            parts_s.append(np.repeat(cs, n_j))
            parts_q.append(np.repeat(cq, n_j))
            parts_local.append(np.full(len(cn) * n_j, -1))
        row_node, row_pair, row_prob, row_kind, row_s, row_q, row_local = (
            np.concatenate(v) for v in (parts_node, parts_pair, parts_prob, parts_kind, parts_s, parts_q, parts_local))
        # bodies: a σ row's own (its successors are support nodes); j's rows with the same pair and
        # the same q_j' = δ(q_j, s) share one (their successors are the ⊤ nodes (s', q_j'))
        num_pairs = num_s * num_a
        sigma_rows = np.flatnonzero(row_kind == -1)
        dev_rows = np.flatnonzero(row_kind >= 0)
        q_next = np.zeros(len(row_pair), dtype=np.int64)
        for j in range(n_agents):
            mine = dev_rows[row_kind[dev_rows] == j]
            q_next[mine] = punishment.deviated_values[j].next_q[row_q[mine], row_s[mine]]
        width = max(num_q, default=1)
        body_key = (row_kind[dev_rows] * num_pairs + row_pair[dev_rows]) * width + q_next[dev_rows]
        keys, inverse = np.unique(body_key, return_inverse=True)
        row_body = np.empty(len(row_pair), dtype=np.int64)
        row_body[sigma_rows] = np.arange(len(sigma_rows))
        row_body[dev_rows] = len(sigma_rows) + inverse.reshape(-1)
        kind_pair, body_q = np.divmod(keys, width)
        body_kind, dev_pair = np.divmod(kind_pair, num_pairs)
        body_pair = np.concatenate([row_pair[sigma_rows], dev_pair])
        # entries: the cells of each body's pair, and their successor nodes
        entry_body, cell = sets.cells_of(body_pair)
        succ = sets.cells[cell]
        entry_node = np.empty(len(cell), dtype=np.int64)
        sigma = entry_body < len(sigma_rows)
        if sigma.any():  # σ's bodies: the support's successor of the same state
            src, tgt = support.source[t], support.target[t]
            edge_key = src * num_s + support.state[t + 1][tgt]
            order = np.argsort(edge_key, kind="stable")
            want = row_local[sigma_rows[entry_body[sigma]]] * num_s + succ[sigma]
            pos = np.minimum(np.searchsorted(edge_key[order], want), max(len(order) - 1, 0))
            if len(order) == 0 or not np.array_equal(edge_key[order][pos], want):
                raise ValueError("a cell of C is no successor in π's support graph: the sets and the support graph "
                                 "were built on different models")
            entry_node[sigma] = base[t + 1] + tgt[order][pos]
        nxt = []
        dev_body = entry_body[~sigma] - len(sigma_rows)  # (bodies in key order: by agent first)
        dev_succ = succ[~sigma]
        dev_kind = body_kind[dev_body]
        dev_nodes = np.empty(len(dev_body), dtype=np.int64)
        for j in range(n_agents):
            mine = dev_kind == j
            if not mine.any():
                nxt.append(np.zeros(0, dtype=np.int64))
                continue
            q2 = body_q[dev_body[mine]]
            dev_nodes[mine] = top_nodes(j, dev_succ[mine], q2)
            nxt.append(distinct(j, dev_succ[mine] * num_q[j] + q2))
        entry_node[~sigma] = dev_nodes
        reached = nxt
        lens = np.bincount(entry_body, minlength=len(body_pair))
        ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        steps.append(RobustStep(compact_ids(row_node), row_pair.astype(np.int64), row_prob, ptr, compact_ids(entry_node),
                                compact_ids(cell), compact_ids(row_body)))
    graph = NodeTable(policy, node_state, np.concatenate(machine_parts, axis=1), int(base[0]))
    return RobustProblem(model, graph, layers, steps, horizon)
