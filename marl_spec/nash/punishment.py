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

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from ..markov.empirical import EmpiricalGame
from ..policy import INITIAL_MEMORY, DeterministicPolicy
from ..progress import ProgressCallback, Steps
from ..spectrl.reward_machine import RewardMachine
from .matrix_game import ZeroSumSolver
from .minmax import PunisherValues, solve_deviated_game

__all__ = [
    "PunishmentGames", "SupportGraph", "support_graph", "deviation_values", "punishment_tables",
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
        tops: per agent, V^⊤ on M̃ × ℛ_j and the coalition's min-max strategies.
    """

    model: EmpiricalGame
    machines: tuple[RewardMachine, ...]
    labels: tuple[np.ndarray, ...]
    tops: tuple[PunisherValues, ...]

    @classmethod
    def solve(
        cls, model: EmpiricalGame, machines: Sequence[RewardMachine], solver: ZeroSumSolver,
        on_progress: ProgressCallback | None = None,
    ) -> PunishmentGames:
        """Min-max value iteration on M̃ × ℛ_j for every agent j (once per search); ``on_progress``
        gets ("punishment games", steps done, n·H)."""
        machines = tuple(machines)
        tick = Steps(on_progress, "punishment games", len(machines) * model.horizon)
        tops = tuple(solve_deviated_game(model, machines[j], j, solver=solver, tick=tick) for j in range(len(machines)))
        return cls(model, machines, tuple(rm.labels_of(model.states) for rm in machines), tops)


@dataclass
class SupportGraph:
    """π's run in M̃ as a layered DAG: per t, nodes (s, m, q⃗) and their successors."""

    layers: list[list[tuple[int, Hashable, tuple[int, ...]]]]
    actions: list[list[int]]  # σ(s, m) as a joint-action index, per node
    succ: list[list[tuple[np.ndarray, np.ndarray]]]  # per node: (successor node indices, probabilities)

    @property
    def num_nodes(self) -> int:
        """Total number of (t, s, m, q⃗) nodes over all layers."""
        return sum(len(layer) for layer in self.layers)

    def memories(self) -> int:
        """Number of distinct policy memories reached in M̃ (|M| in the PAC bound of Alg. 5)."""
        return len({node[1] for layer in self.layers for node in layer})


def support_graph(model: EmpiricalGame, policy: DeterministicPolicy, rms: Sequence[RewardMachine], labels: Sequence[np.ndarray]) -> SupportGraph:
    """Forward pass over the support of π in M̃ for t = 0 … H."""
    horizon = model.horizon
    states = model.states
    s0 = 0
    root = (s0, policy.read_first(INITIAL_MEMORY, states[s0]), tuple(rm.initial for rm in rms))
    layers = [[root]]
    actions: list[list[int]] = []
    succ: list[list[tuple[np.ndarray, np.ndarray]]] = []
    advance_cache: dict[tuple[Hashable, int, int], Hashable] = {}
    for t in range(horizon):
        index: dict[tuple[int, Hashable, tuple[int, ...]], int] = {}
        nxt_layer: list[tuple[int, Hashable, tuple[int, ...]]] = []
        layer_actions, layer_succ = [], []
        for s, m, qs in layers[t]:
            a = policy.action_index(m, states[s])
            layer_actions.append(a)
            nxt, cnt = model.next_states[s][a], model.counts[s][a]
            probs = cnt / cnt.sum()
            qs2 = tuple(int(rm.table[q, lab[s]]) for rm, q, lab in zip(rms, qs, labels))
            ids = np.empty(len(nxt), dtype=np.int64)
            for k, s2 in enumerate(nxt.tolist()):
                key = (m, s, s2)
                m2 = advance_cache.get(key)
                if m2 is None:
                    m2 = policy.advance(m, states[s], states[s2])
                    advance_cache[key] = m2
                node = (s2, m2, qs2)
                i = index.get(node)
                if i is None:
                    i = index[node] = len(nxt_layer)
                    nxt_layer.append(node)
                ids[k] = i
            layer_succ.append((ids, probs))
        actions.append(layer_actions)
        succ.append(layer_succ)
        layers.append(nxt_layer)
    return SupportGraph(layers, actions, succ)


def deviation_values(
    graph: SupportGraph, model: EmpiricalGame, tops: Sequence[PunisherValues]
) -> tuple[list[float], list[float]]:
    """(dev_j, Ĵ_j) for every agent j by backward induction over the support graph."""
    horizon = model.horizon
    sizes = model.action_sizes
    strides = [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]
    devs, scores = [], []
    for j, top in enumerate(tops):
        stride, n_j = strides[j], sizes[j]
        last = graph.layers[horizon]
        jv = np.array([top.reward[s, qs[j]] for s, _, qs in last], dtype=np.float64)
        dv = jv.copy()
        for t in range(horizon - 1, -1, -1):
            layer = graph.layers[t]
            new_j = np.empty(len(layer))
            new_d = np.empty(len(layer))
            after = top.after[t]
            for i, (s, _, qs) in enumerate(layer):
                ids, probs = graph.succ[t][i]
                r = top.reward[s, qs[j]]
                new_j[i] = r + probs @ jv[ids]
                follow = probs @ dv[ids]
                a = graph.actions[t][i]
                own = (a // stride) % n_j
                base = a - own * stride
                best = follow
                for alt in range(n_j):
                    if alt != own:
                        v = after[s, base + alt * stride, qs[j]]
                        if v > best:
                            best = v
                new_d[i] = r + best
            jv, dv = new_j, new_d
        devs.append(float(dv[0]))
        scores.append(float(jv[0]))
    return devs, scores


def unilateral_deviations(a: int, stride: int, n_j: int) -> list[int]:
    """The joint-action indices that differ from ``a`` in agent j's component only (j's actions
    at ``stride`` in the mixed-radix joint index, ``n_j`` of them), in increasing order of j's action."""
    own = (a // stride) % n_j
    base = a - own * stride
    return [base + alt * stride for alt in range(n_j) if alt != own]

def punishment_tables(
    graph: SupportGraph, model: EmpiricalGame, tops: Sequence[PunisherValues]
) -> list[dict[tuple[int, int, int], dict[tuple[int, ...], float]]]:
    """PUNSTRAT: τ[j] on every ⊤ state (t, s, q_j) reachable after a deviation of j from π.

    Entry points are the successors of every deviation from the support; the closure runs
    forward under every action of j and the support of the coalition's strategy.
    """
    horizon = model.horizon
    sizes = model.action_sizes
    strides = [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]
    tables = []
    for j, top in enumerate(tops):
        stride, n_j = strides[j], sizes[j]
        frontier: set[tuple[int, int]] = set()
        table: dict[tuple[int, int, int], dict[tuple[int, ...], float]] = {}
        pending: list[set[tuple[int, int]]] = [set() for _ in range(horizon + 1)]
        for t in range(horizon):
            seen: set[tuple[int, int, int]] = set()  # nodes differing only in memory or q_{-j} add the same entries
            for i, (s, _, qs) in enumerate(graph.layers[t]):
                a = graph.actions[t][i]
                if (s, a, qs[j]) in seen:
                    continue
                seen.add((s, a, qs[j]))
                q2 = int(top.next_q[qs[j], s])
                for a_alt in unilateral_deviations(graph.actions[t][i], stride, n_j):
                    for s2 in model.next_states[s][a_alt].tolist():
                        pending[t + 1].add((s2, q2))
        others = [k for k in range(len(sizes)) if k != j]
        for t in range(horizon + 1):
            frontier = pending[t]
            if t == horizon:
                break
            after = pending[t + 1]
            for s, q in frontier:
                dist = top.strategy(t, s, q)
                table[(t, s, q)] = dist
                q2 = int(top.next_q[q, s])
                for coalition in dist:
                    base = sum(c * strides[k] for k, c in zip(others, coalition))  # j's own action 0
                    for alt in range(n_j):
                        after.update((s2, q2) for s2 in model.next_states[s][base + alt * stride].tolist())
        tables.append(table)
    return tables
