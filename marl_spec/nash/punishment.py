"""The punishment game ℳ̃_j^π of a candidate (Thm. 6.8) and VERIFYNASH's values (Alg. 6).

Before j deviates (flag ⊥) the coalition's actions are ignored and σ is played, so the
reachable ⊥ states are exactly the support of π's own run in M̃: nodes (t, s, m, q⃗) with m
the path policy's memory and q⃗ every agent's reward-machine state. On them, for each j,

    Ĵ_j:  J_t(x) = δ_r^j(s, q_j) + Σ_{s'} P̃(s, σ(s,m), s') · J_{t+1}(x')
    dev_j: D_t(x) = δ_r^j(s, q_j) + max( Σ_{s'} P̃(s, σ, s') · D_{t+1}(x'),
                                        max_{a_j ≠ σ_j} W^j_t(s, (a_j, σ_{−j}), q_j) )

with J_H = D_H = δ_r^j and W^j the deviated-game values of ``minmax.PunisherValues``
(deviating sets the flag to ⊤, after which the coalition plays its min-max strategy).
dev_j = D_0(root) is the min-max value of ℳ̃_j^π and Ĵ_j(π) = J_0(root) is j's exact score
on the same estimated model.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..arrays import unique_bounded, unique_rows
from ..markov.empirical import EmpiricalGame
from ..policy import INITIAL_MEMORY, DeterministicPolicy, IndexablePolicy, ReadsNext
from ..progress import ProgressCallback, Steps
from ..spectrl.reward_machine import RewardMachine
from ..tables import KeyTable, PairTable
from .matrix_game import ZeroSumSolver
from .minmax import PunisherValues, solve_deviated_game

__all__ = [
    "PunishmentGames",
    "SupportGraph",
    "deviation_values",
    "punishment_tables",
    "support_graph",
    "unilateral_deviations",
]


@dataclass(frozen=True, eq=False)
class PunishmentGames:
    """What every punishment game ℳ̃_j^π shares, whatever the candidate π: the estimated model M̃,
    the reward machines ℛ_j, their labels of M̃'s states, and the deviated-game values V^⊤ of
    every agent j (``minmax.PunisherValues``; Thm. 6.8).

    Attributes:
        model: M̃ from BFS-ESTIMATE.
        machines: ℛ_j per agent, in the model's agent order.
        labels: per agent, ℛ_j's label of every state of M̃.
        deviated_values: per agent, V^⊤ on M̃ × ℛ_j and the coalition's min-max strategies.
    """

    model: EmpiricalGame
    machines: tuple[RewardMachine, ...]
    labels: tuple[np.ndarray, ...]
    deviated_values: tuple[PunisherValues, ...]

    @classmethod
    def solve(
        cls, model: EmpiricalGame, machines: Sequence[RewardMachine], solver: ZeroSumSolver,
        on_progress: ProgressCallback | None = None,
    ) -> PunishmentGames:
        """Min-max value iteration on M̃ × ℛ_j for every agent j (once per search); ``on_progress``
        gets ("punishment games", steps done, n·H)."""
        machines = tuple(machines)
        tick = Steps(on_progress, "punishment games", len(machines) * model.horizon)
        deviated_values = tuple(
            solve_deviated_game(model, machines[j], j, solver=solver, tick=tick) for j in range(len(machines)))
        return cls(model, machines, tuple(rm.labels_of(model.states) for rm in machines), deviated_values)

    @property
    def tops(self) -> tuple[PunisherValues, ...]:
        """The same as ``deviated_values`` (V^⊤, "V top"), under its short name."""
        return self.deviated_values


@dataclass(eq=False)
class SupportGraph:
    """π's run in M̃ as a layered DAG: per t, nodes (s, m, q⃗) and their successors.

    Stored as arrays per layer t (node k of layer t is (``state[t][k]``, ``memory[t][k]``,
    ``machine[t][:, k]``)); for t < H, σ's joint action per node and the successors as flat
    arrays: edge e leaves node ``source[t][e]`` for node ``target[t][e]`` of layer t + 1 with
    probability ``prob[t][e]`` (a node's edges together, in increasing order of the successor
    state). ``layers``, ``actions`` and ``succ`` give the same graph as Python lists.
    """

    state: list[npt.NDArray[np.int64]]
    memory: list[npt.NDArray[np.int64]]  # ids into ``memory_values``
    machine: list[npt.NDArray[np.int64]]  # (agents, nodes): every agent's reward-machine state
    action: list[npt.NDArray[np.int64]]  # σ(s, m) as a joint-action index, per node (t < H)
    source: list[npt.NDArray[np.int64]]
    target: list[npt.NDArray[np.int64]]
    prob: list[npt.NDArray[np.float64]]
    memory_values: list[Hashable]
    _lists: tuple[list[Any], list[Any], list[Any]] | None = field(default=None, repr=False)

    @property
    def num_nodes(self) -> int:
        """Total number of (t, s, m, q⃗) nodes over all layers."""
        return sum(len(layer) for layer in self.state)

    def memories(self) -> int:
        """Number of distinct policy memories reached in M̃ (|M| in the PAC bound of Alg. 5)."""
        seen = np.zeros(len(self.memory_values), dtype=bool)  # memories are ids into memory_values
        for layer in self.memory:
            seen[layer] = True
        return int(np.count_nonzero(seen))

    def _as_lists(self) -> tuple[list[Any], list[Any], list[Any]]:
        if self._lists is None:
            layers = [
                [(s, self.memory_values[m], tuple(q)) for s, m, q in zip(st.tolist(), mem.tolist(), mac.T.tolist())]
                for st, mem, mac in zip(self.state, self.memory, self.machine)
            ]
            actions = [a.tolist() for a in self.action]
            succ = []
            for t, src in enumerate(self.source):
                bounds = np.searchsorted(src, np.arange(len(self.state[t]) + 1))
                succ.append([(self.target[t][lo:hi], self.prob[t][lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])])
            self._lists = (layers, actions, succ)
        return self._lists

    @property
    def layers(self) -> list[list[tuple[int, Hashable, tuple[int, ...]]]]:
        """Per t, the nodes (s, m, q⃗) in order."""
        return self._as_lists()[0]

    @property
    def actions(self) -> list[list[int]]:
        """Per t < H, σ(s, m) of every node as a joint-action index."""
        return self._as_lists()[1]

    @property
    def succ(self) -> list[list[tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]]]:
        """Per t < H, per node: (successor node indices in layer t + 1, probabilities)."""
        return self._as_lists()[2]


def _ids_by_first_sight(keys: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(the position of each distinct key's first occurrence, in order of first occurrence; each
    key's rank in that order). The first occurrences are the least positions per distinct key (one
    unordered sort, not the stable one ``np.unique(return_index=True)`` needs)."""
    _, inverse = np.unique(keys, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    first = np.full(int(inverse.max()) + 1 if len(inverse) else 0, len(keys), dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(len(keys), dtype=np.int64))
    order = np.argsort(first)  # distinct positions: any sort gives the same order
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return first[order], rank[inverse]


def _combined(columns: Sequence[npt.NDArray[np.int64]], bounds: Sequence[int]) -> npt.NDArray[np.int64]:
    """One int64 key per row of non-negative ``columns`` (each below its bound), in mixed radix;
    where the radix does not fit in 63 bits, the rows' ranks among the distinct rows."""
    if math.prod(max(int(b), 1) for b in bounds) < 2**62:
        key = np.zeros(len(columns[0]), dtype=np.int64)
        for col, b in zip(columns, bounds):
            key = key * max(int(b), 1) + col
        return key
    _, inverse = unique_rows(np.stack(columns, axis=1))
    return np.asarray(inverse, dtype=np.int64).reshape(-1)


def support_graph(model: EmpiricalGame, policy: DeterministicPolicy, rms: Sequence[RewardMachine], labels: Sequence[np.ndarray]) -> SupportGraph:
    """Forward pass over the support of π in M̃ for t = 0 … H.

    Layer by layer in array operations: σ and α are called once per distinct (memory, s) and
    (memory, s, s'), the machines step by table look-ups, and the nodes of layer t + 1 are the
    distinct (s', m', q⃗') in order of first sight. A policy with ``read_next(memory, s')``
    (``policy.ReadsNext``: α once s has been read, as ``PathPolicy`` has) is asked once per distinct
    (memory, s') instead, and one with ``indexed(states)`` (``policy.IndexablePolicy``:
    ``PlannedPolicy``) answers for whole arrays at once.
    """
    horizon, states, num_s = model.horizon, model.states, model.num_states
    memories: list[Hashable] = []
    sigma: Callable[[npt.NDArray[np.int64], npt.NDArray[np.int64]], npt.NDArray[np.int64]]
    alpha: Callable[[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]], npt.NDArray[np.int64]]
    if isinstance(policy, IndexablePolicy):  # σ and α on arrays, memory ids the policy's own
        ix = policy.indexed(states)
        memories.extend(map(ix.memory, range(ix.num_memories)))
        first, sigma, alpha = ix.first(0), ix.action, ix.advance
    else:
        ids: dict[Hashable, int] = {}

        def memory_id(memory: Hashable) -> int:
            mid = ids.get(memory)
            if mid is None:
                mid = ids[memory] = len(memories)
                memories.append(memory)
            return mid

        def sigma_of(keys: npt.NDArray[np.int64]) -> list[int]:  # (memory id, s) in mixed radix → σ's joint action
            return [policy.action_index(memories[i], states[j]) for i, j in zip(*(x.tolist() for x in np.divmod(keys, num_s)))]

        def alpha_of(keys: npt.NDArray[np.int64]) -> list[int]:  # (memory id, s, s') in mixed radix → memory id
            out = []
            for key in keys.tolist():
                mem_s, j2 = divmod(key, num_s)
                i, j = divmod(mem_s, num_s)
                out.append(memory_id(policy.advance(memories[i], states[j], states[j2])))
            return out

        sigma_table = KeyTable(sigma_of)  # (sorted keys: a policy may have thousands of memories)
        alpha_table = KeyTable(alpha_of)
        next_table = None
        if isinstance(policy, ReadsNext):  # α without s, for memories that have read s (PathPolicy)
            read_next = policy.read_next
            next_table = PairTable(
                lambda m, s2: [memory_id(read_next(memories[i], states[j])) for i, j in zip(m.tolist(), s2.tolist())])
        first = memory_id(policy.read_first(INITIAL_MEMORY, states[0]))

        def sigma(m: npt.NDArray[np.int64], s: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
            return sigma_table(m * num_s + s)

        def alpha(m: npt.NDArray[np.int64], s: npt.NDArray[np.int64], s2: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
            if next_table is not None:
                return next_table(m, s2)
            return alpha_table((m * num_s + s) * num_s + s2)

    tables = [rm.table for rm in rms]
    sizes = [rm.size for rm in rms]
    label_arrays = [np.asarray(lab, dtype=np.int64) for lab in labels]
    state = [np.zeros(1, dtype=np.int64)]
    memory = [np.array([first], dtype=np.int64)]
    machine = [np.array([[rm.initial] for rm in rms], dtype=np.int64).reshape(len(rms), 1)]
    action, source, target, prob = [], [], [], []
    for _ in range(horizon):
        s, m, q = state[-1], memory[-1], machine[-1]
        a = sigma(m, s)
        src, s2, p = model.successors(s * model.num_joint_actions + a)
        q2 = np.stack([tab[qj, lab[s]] for tab, qj, lab in zip(tables, q, label_arrays)])[:, src] if len(rms) else q[:, src]
        m2 = alpha(m[src], s[src], s2)
        pick, node = _ids_by_first_sight(_combined([m2, *q2, s2], [len(memories), *sizes, num_s]))
        action.append(a), source.append(src), target.append(node), prob.append(p)
        state.append(s2[pick]), memory.append(m2[pick]), machine.append(q2[:, pick])
    return SupportGraph(state, memory, machine, action, source, target, prob, memories)


def deviation_values(
    graph: SupportGraph, model: EmpiricalGame, deviated_values: Sequence[PunisherValues]
) -> tuple[list[float], list[float]]:
    """(dev_j, Ĵ_j) for every agent j by backward induction over the support graph (the
    expectations as sums over each node's edges, in edge order)."""
    horizon = model.horizon
    sizes = model.action_sizes
    strides = [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]
    devs, scores = [], []
    for j, punisher in enumerate(deviated_values):
        stride, n_j = strides[j], sizes[j]
        jv = punisher.reward[graph.state[horizon], graph.machine[horizon][j]].astype(np.float64)
        dv = jv.copy()
        for t in range(horizon - 1, -1, -1):
            s, qj, a = graph.state[t], graph.machine[t][j], graph.action[t]
            src, dst, p = graph.source[t], graph.target[t], graph.prob[t]
            r = punisher.reward[s, qj]
            new_j = r + np.bincount(src, weights=p * jv[dst], minlength=len(s))
            best = np.bincount(src, weights=p * dv[dst], minlength=len(s))  # following σ
            own = (a // stride) % n_j
            base = a - own * stride
            after = punisher.after[t]
            for alt in range(n_j):  # deviating to alt (then punished): W^j_t(s, (alt, σ_{−j}), q_j)
                value = after[s, base + alt * stride, qj]
                np.maximum(best, np.where(own == alt, -np.inf, value), out=best)
            jv, dv = new_j, r + best
        devs.append(float(dv[0]))
        scores.append(float(jv[0]))
    return devs, scores


def unilateral_deviations(a: int, stride: int, n_j: int) -> list[int]:
    """The joint-action indices that differ from ``a`` in agent j's component only (j's actions
    at ``stride`` in the mixed-radix joint index, ``n_j`` of them), in increasing order of j's action."""
    own = (a // stride) % n_j
    base = a - own * stride
    return [base + alt * stride for alt in range(n_j) if alt != own]


Successors = Callable[[npt.NDArray[np.int64]], tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]]
"""Given rows s·|A| + a, (position in the rows, successor state) of more successors to reckon with."""


def punishment_tables(
    graph: SupportGraph, model: EmpiricalGame, deviated_values: Sequence[PunisherValues],
    states: Sequence[Hashable] | None = None, also: Successors | None = None,
) -> list[dict[tuple[int, Any, int], dict[tuple[int, ...], float]]]:
    """PUNSTRAT: τ[j] on every ⊤ state (t, s, q_j) reachable after a deviation of j from π.

    Entry points are the successors of every deviation from the support; the closure runs
    forward under every action of j and the support of the coalition's strategy. The ⊤
    states of each t are a mask over (s, q_j), advanced in array operations. The tables are keyed
    by (t, s, q_j) with s the model's state index, or ``states[s]`` when ``states`` is given.
    A row's successors are M̃'s, and those ``also`` lists for it (states of M̃ that a certificate
    reckons with although the row never showed them: the composed cells of factored sets), so
    that π ⋈ τ punishes wherever the certificate's graph assumes it does.
    """
    horizon = model.horizon
    sizes = model.action_sizes
    n_a, num_s = model.num_joint_actions, model.num_states
    strides = [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]
    tables = []
    for j, punisher in enumerate(deviated_values):
        stride, n_j, num_q = strides[j], sizes[j], punisher.next_q.shape[0]
        offsets = punisher.coalition_offsets(sizes)
        reached = np.zeros((horizon + 1, num_s, num_q), dtype=bool)
        for t in range(horizon):  # the entry points: j's deviations from the support at t
            s, qj, a = graph.state[t], graph.machine[t][j], graph.action[t]
            pick, _ = _ids_by_first_sight(_combined([s, a, qj], [num_s, n_a, num_q]))
            s, qj, a = s[pick], qj[pick], a[pick]
            own = (a // stride) % n_j
            base = s * n_a + a - own * stride
            dev = [own != alt for alt in range(n_j)]
            rows = np.concatenate([base[d] + alt * stride for alt, d in enumerate(dev)])
            _mark(reached[t + 1], model, rows, np.concatenate([punisher.next_q[qj[d], s[d]] for d in dev]), also)
        table: dict[tuple[int, Any, int], dict[tuple[int, ...], float]] = {}
        for t in range(horizon):  # the closure under j's actions and the coalition's strategy
            s, q = np.nonzero(reached[t])
            pos, act, prob = punisher.play(t, s, q)  # every coalition action of τ[j]'s support
            named = s.tolist() if states is None else [states[k] for k in s.tolist()]
            _strategies(table, t, named, q, pos, act, prob, punisher.coalition_actions)
            base, q_all = s[pos] * n_a + offsets[act], punisher.next_q[q, s][pos]
            rows = np.concatenate([base + alt * stride for alt in range(n_j)])
            _mark(reached[t + 1], model, rows, np.tile(q_all, n_j), also)
        tables.append(table)
    return tables


def _mark(
    reached: npt.NDArray[np.bool_], model: EmpiricalGame, rows: npt.NDArray[np.int64], q2: npt.NDArray[np.int64],
    also: Successors | None = None,
) -> None:
    """``reached[s', q2[i]] = True`` for every successor s' of M̃'s row ``rows[i]``, and every one
    ``also`` lists for it (each distinct (row, q2) once)."""
    num_q = reached.shape[1]
    keys, _ = unique_bounded(rows * num_q + q2, model.num_states * model.num_joint_actions * num_q)
    rows_u, q_u = np.divmod(keys, num_q)
    src, s2 = model.successor_states(rows_u)
    reached[s2, q_u[src]] = True
    if also is not None:
        src, s2 = also(rows_u)
        reached[s2, q_u[src]] = True


def _strategies(
    table: dict[tuple[int, Any, int], dict[tuple[int, ...], float]], t: int, s: Sequence[Any],
    q: npt.NDArray[np.int64], pos: npt.NDArray[np.int64], act: npt.NDArray[np.int64], prob: npt.NDArray[np.float64],
    actions: Sequence[tuple[int, ...]],
) -> None:
    """``table[(t, s[i], q[i])]`` = τ[j] at that state (``PunisherValues.strategy``) for every i, in
    order, from ``PunisherValues.play``'s flat support (``pos``, ``act``, ``prob``)."""
    order = np.argsort(pos, kind="stable")  # each state's actions together, in increasing order
    bounds = np.searchsorted(pos[order], np.arange(len(s) + 1)).tolist()
    names = [actions[k] for k in act[order].tolist()]
    probs = prob[order].tolist()
    for key, lo, hi in zip(zip(itertools.repeat(t), s, q.tolist()), bounds[:-1], bounds[1:]):
        table[key] = {names[lo]: probs[lo]} if hi - lo == 1 else dict(zip(names[lo:hi], probs[lo:hi]))
