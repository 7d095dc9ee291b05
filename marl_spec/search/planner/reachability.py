"""Layered reachability: the nodes x = (s, q⃗) of each layer t = 0 … H reachable from (s₀, q⃗₀) in M̃.

Every successor of a node shares the machine states q⃗' = δ(q⃗, L(s)) (each ℛ_j reads the label
of the state it leaves), so the successors of a (node, joint action) pair are M̃'s row of
(s, a) mapped into layer t + 1: one sparse pair → child matrix per layer
(``layer_transitions``), and every expectation of the backward pass is a sparse product.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ...arrays import ranges, unique_bounded
from ...markov.empirical import EmpiricalGame
from ...spectrl.reward_machine import RewardMachine

__all__ = ["Layer", "forward_layers", "layer_transitions", "same_transitions"]

_MAX_CODE = 2**62


@dataclass
class Layer:
    """Nodes (s, q⃗) of one layer t, with code(q⃗) and where their successors sit in layer t + 1."""

    s: npt.NDArray[np.int64]  # (N,) model state
    q: npt.NDArray[np.int64]  # (N, n) machine states
    code: npt.NDArray[np.int64]  # (N,) code(q⃗), mixed radix over |Q_j|
    next_code: npt.NDArray[np.int64] | None = None  # (N,) code(δ(q⃗, L(s))), shared by every successor
    group: npt.NDArray[np.int64] | None = None  # (N,) index of next_code among the layer's distinct ones
    child_of: npt.NDArray[np.int64] | None = None  # (G, |S̃|) node of (s', next code g) in layer t + 1, −1 if none
    nbr_start: npt.NDArray[np.int64] | None = None  # (N + 1,) offsets of each node's successors under any action
    nbr_child: npt.NDArray[np.int64] | None = None  # (E,) those successors (nodes of layer t + 1)


def forward_layers(
    model: EmpiricalGame, rms: Sequence[RewardMachine], labels: Sequence[npt.NDArray[np.int64]]
) -> list[Layer]:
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
    layers = [Layer(s=np.array([0], dtype=np.int64), q=q0, code=(q0 * qstride).sum(axis=1))]
    for _t in range(model.horizon):
        layer = layers[-1]
        q2 = np.stack([next_q[j][layer.q[:, j], layer.s] for j in range(n)], axis=1)  # (N, n)
        layer.next_code = (q2 * qstride).sum(axis=1)
        codes, layer.group = unique_bounded(layer.next_code, qprod)
        lo, hi = adj.indptr[layer.s], adj.indptr[layer.s + 1]
        lens = hi - lo
        node_of_edge = np.repeat(np.arange(len(layer.s)), lens)
        succ = adj.indices[ranges(lo, lens)]
        key = succ.astype(np.int64) * qprod + layer.next_code[node_of_edge]
        keys, child = unique_bounded(key, num_s * qprod)
        layer.child_of = np.full((len(codes), num_s), -1, dtype=np.int64)
        layer.child_of[layer.group[node_of_edge], succ] = child
        layer.nbr_start = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        layer.nbr_child = child
        nxt_s = keys // qprod
        rem = keys % qprod
        nxt_q = np.stack([(rem // qstride[j]) % radix[j] for j in range(n)], axis=1)
        layers.append(Layer(s=nxt_s.astype(np.int64), q=nxt_q.astype(np.int64), code=rem.astype(np.int64)))
    return layers


def layer_transitions(model: EmpiricalGame, layer: Layer, num_next: int) -> sp.csr_matrix:
    """The pair → child matrix of one layer: row i·|A| + a is P̃(s_i, a, ·) over the nodes of layer t + 1."""
    num_a, num_s = model.num_joint_actions, model.num_states
    matrix = model.matrix
    ptr = np.asarray(matrix.indptr, dtype=np.int64)
    assert layer.group is not None and layer.child_of is not None
    # a node's rows s·|A| … s·|A| + |A| − 1 are one run of M̃'s entries: the rows M̃[rows] copies, in order
    lo = ptr[layer.s * num_a]
    lens = ptr[(layer.s + 1) * num_a] - lo
    at = ranges(lo, lens)
    row_lens = np.diff(ptr).reshape(num_s, num_a)[layer.s].ravel()
    # int32 indices where they fit, as the CSR constructor would choose (given int32, it has nothing to check)
    index = np.int32 if max(len(at), layer.child_of.size, num_next) < 2**31 else np.int64
    indptr = np.zeros(len(row_lens) + 1, dtype=index)
    np.cumsum(row_lens, out=indptr[1:])
    child_of = layer.child_of.ravel().astype(index)
    cols = child_of[np.repeat((layer.group * num_s).astype(index), lens) + matrix.indices[at].astype(index)]
    data = np.asarray(matrix.data[at], dtype=np.float64)
    return sp.csr_matrix((data, cols, indptr), shape=(len(row_lens), num_next))


def same_transitions(layer: Layer, nxt: Layer) -> bool:
    """Whether layer t's pair → child matrix is layer t + 1's (the same nodes, and the same successor
    nodes by index): typical once the reachable (s, q⃗) have saturated."""
    return (
        len(layer.s) == len(nxt.s) and nxt.child_of is not None and layer.child_of is not None
        and np.array_equal(layer.s, nxt.s) and np.array_equal(layer.group, nxt.group)
        and np.array_equal(layer.child_of, nxt.child_of)
    )
