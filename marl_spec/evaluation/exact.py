"""Exact evaluation with the game's true model: J_i, br_i and ε_min by dynamic programming.

    J_i(π)   = Pr_{ζ ~ D_π}[ζ₀:H ⊨ φ_i]
    ε_min(π) = max_i  J_i(π₋ᵢ, br_i(π)) − J_i(π)

The DP runs over nodes (s, m) — state and policy memory, integer-indexed — per step t, with the
values of every reward-machine state q of φ_i held side by side in one row (a node's array
``V_t[n, q]``), so the RM state never multiplies the node count:

    V_t(n, q)      = r(q, s) + Σ_a π(a | n, t) Σ_{s'} P(s' | s, a) V_{t+1}(n', δ(q, s))
    Q^br_t(n, q, a_i) = r(q, s) + Σ_{a₋ᵢ} π₋ᵢ(a₋ᵢ | n, t) Σ_{s'} P(s' | s, (a_i, a₋ᵢ)) V^br_{t+1}(n', δ(q, s))
    V^br_t(n, q)   = max_{a_i} Q^br_t(n, q, a_i),        V_H(n, q) = V^br_H(n, q) = r(q, s_H)

with n' = (s', next_memory(m, s, a, s', t)), r the RM's reward (+1 entering, −1 leaving
acceptance, Thm. 6.7) and δ its transition. The best response of i maximizes over i's action at
every node while the others draw from the marginal of the policy's joint action distribution;
the policy's memory reads the actual joint action, so deviations trigger its punishments exactly
as in play.

Two passes per agent: forward, the nodes reachable at each t under every action of i and π's
support for the others (π's own joint actions are among them); backward, the values, one sparse
matrix product per step. The policy is queried once per (node, t) and its memory updates once
per (node, joint action) — across t too when the policy declares ``memory_ignores_time`` —
and those answers are shared by all agents.

No sampler is involved and no simulator step is taken: this reads the true model, which
algorithms never do.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse

from ..errors import GameCapabilityError
from ..markov.protocols import has_transition_model
from ..markov.sampler import joint_actions_of
from ..progress import ProgressCallback, Steps
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..types import AgentID, EnvState
from ..validation import check_distribution, check_game_and_specs, check_policy, check_specs_on_state, positive_int
from .result import Evaluation

__all__ = ["BestResponse", "exact_best_response", "exact_scores", "initial_state"]


def initial_state(game: Any) -> EnvState:
    """s₀: the game's ``initial_state`` or, failing that, the snapshot after a reset."""
    s0 = getattr(game, "initial_state", None)
    if s0 is not None:
        return s0
    game.reset()
    return game.snapshot()


def _require_model(game: Any, what: str) -> None:
    if not has_transition_model(game):
        raise GameCapabilityError(
            f"{what} needs transition_distribution(state, joint_action) (the true model); "
            f"{type(game).__name__} has none — use exact=False"
        )


class _PolicyGraph:
    """Integer-indexed nodes (s, m) of a policy on the true model, with memoized answers.

    Shared by the agents of one evaluation: the policy's action distributions per (node, t),
    its successor arrays per (node, joint action[, t]) and the model's distributions per
    (s, joint action) are computed once each.
    """

    def __init__(self, game: Any, policy: Any) -> None:
        self.game = game
        self.policy = policy
        self.timeless = bool(getattr(policy, "memory_ignores_time", False))
        self._batch = getattr(policy, "next_memories", None)  # optional batch form of next_memory
        self.ids: dict[tuple[EnvState, Hashable], int] = {}
        self.nodes: list[tuple[EnvState, Hashable]] = []
        self._succ: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._dist: dict[tuple[int, int], tuple[int, dict[tuple[int, ...], float]]] = {}
        self._sigs: dict[tuple[Any, ...], int] = {}
        self.on_store = _BlockStore()
        self.dev_store = _BlockStore()
        self._model: dict[tuple[EnvState, tuple[int, ...]], Mapping[EnvState, float]] = {}
        self._uniform: dict[tuple[Any, ...], np.ndarray] = {}  # (s, a, m') → successor ids when m' is the same for every s'
        self.root = self.node(initial_state(game), policy.initial_memory())

    def node(self, s: EnvState, m: Hashable) -> int:
        key = (s, m)
        nid = self.ids.get(key)
        if nid is None:
            nid = self.ids[key] = len(self.nodes)
            self.nodes.append(key)
        return nid

    def dist(self, nid: int, t: int) -> tuple[int, dict[tuple[int, ...], float]]:
        """π(· | m, s, t) at node ``nid``, with an id shared by equal distributions (its signature)."""
        key = (nid, t)
        out = self._dist.get(key)
        if out is None:
            s, m = self.nodes[nid]
            d = {tuple(a): float(p) for a, p in self.policy.action_distribution(m, s, t).items() if p > 0}
            sig = self._sigs.setdefault(tuple(d.items()), len(self._sigs))
            out = self._dist[key] = (sig, d)
        return out

    def successors(self, nid: int, joint: tuple[int, ...], t: int) -> tuple[np.ndarray, np.ndarray]:
        """(P(s' | s, a) as an array, the successor node ids) after playing ``joint`` at ``nid``."""
        key = (nid, joint) if self.timeless else (nid, joint, t)
        out = self._succ.get(key)
        if out is None:
            s, m = self.nodes[nid]
            mkey = (s, joint)
            model = self._model.get(mkey)
            if model is None:
                model = self._model[mkey] = self.game.transition_distribution(s, joint)
                check_distribution(model, f"transition_distribution(s, {joint})")
            probs = np.fromiter(model.values(), dtype=np.float64, count=len(model))
            if self._batch is not None:
                memories = self._batch(m, s, joint, list(model), t)
            else:
                memories = [self.policy.next_memory(m, s, joint, s2, t) for s2 in model]
            first = memories[0] if memories else None
            if memories and memories.count(first) == len(memories):
                # one memory for every s' (typical once punishing): the ids depend on (s, a, m') only
                ukey = (mkey, first)
                ids = self._uniform.get(ukey)
                if ids is None:
                    ids = self._uniform[ukey] = np.fromiter((self.node(s2, first) for s2 in model), dtype=np.int64, count=len(model))
            else:
                ids = np.fromiter((self.node(s2, m2) for s2, m2 in zip(model, memories)), dtype=np.int64, count=len(model))
            out = self._succ[key] = (probs, ids)
        return out

    def on_policy_block(self, nid: int, t: int) -> int:
        """Row ``nid`` of the on-policy step matrix at t, Σ_a π(a | n, t) P(n' | n, a): its id in ``on_store``."""
        sig, d = self.dist(nid, t)
        key = (nid, sig) if self.timeless else (nid, sig, t)
        block = self.on_store.ids.get(key)
        if block is None:
            parts = [self.successors(nid, a, t) for a in d]
            ids = np.concatenate([c for _, c in parts])
            weights = np.concatenate([p * pa for (p, _), pa in zip(parts, d.values())])
            block = self.on_store.add(key, np.full(len(ids), nid, dtype=np.int64), ids, weights)
        return block

    def deviation_block(self, i: int, n_actions: int, nid: int, t: int) -> int:
        """Rows ``nid·|A_i| + a_i`` of i's best-response step matrix at t,
        Σ_{a₋ᵢ} π₋ᵢ(a₋ᵢ | n, t) P(n' | n, (a_i, a₋ᵢ)) for every action a_i: its id in ``dev_store``."""
        sig, d = self.dist(nid, t)
        key = (i, nid, sig) if self.timeless else (i, nid, sig, t)
        block = self.dev_store.ids.get(key)
        if block is None:
            rows, ids, weights = [], [], []
            for rest, pr in _others(d, i).items():
                for ai in range(n_actions):
                    p, c = self.successors(nid, rest[:i] + (ai,) + rest[i:], t)
                    rows.append(np.full(len(c), nid * n_actions + ai, dtype=np.int64))
                    ids.append(c)
                    weights.append(p * pr)
            block = self.dev_store.add(key, np.concatenate(rows), np.concatenate(ids), np.concatenate(weights))
        return block


class _BlockStore:
    """Memoized per-node blocks (rows, columns, weights) of sparse step matrices, stored end to end
    so that a step's matrix is gathered from its nodes' block ids with a few numpy operations."""

    def __init__(self) -> None:
        self.ids: dict[tuple[Any, ...], int] = {}
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._rows = np.empty(1024, dtype=np.int64)
        self._cols = np.empty(1024, dtype=np.int64)
        self._weights = np.empty(1024, dtype=np.float64)
        self._starts: list[int] = []
        self._lens: list[int] = []
        self._start_array = self._len_array = np.empty(0, dtype=np.int64)  # the lists as of the last flush
        self._size = 0  # entries added
        self._stored = 0  # entries written to the arrays

    def add(self, key: tuple[Any, ...], rows: np.ndarray, cols: np.ndarray, weights: np.ndarray) -> int:
        block = self.ids[key] = len(self._lens)
        self._starts.append(self._size)
        self._lens.append(len(rows))
        self._size += len(rows)
        self._pending.append((rows, cols, weights))
        return block

    def _flush(self) -> None:
        if not self._pending:
            return
        if self._size > len(self._rows):  # grow geometrically: amortized O(1) per entry
            capacity = max(self._size, 2 * len(self._rows))
            for name in ("_rows", "_cols", "_weights"):
                old = getattr(self, name)
                grown = np.empty(capacity, dtype=old.dtype)
                grown[: self._stored] = old[: self._stored]
                setattr(self, name, grown)
        rows, cols, weights = (np.concatenate(parts) for parts in zip(*self._pending))
        end = self._stored + len(rows)
        self._rows[self._stored : end], self._cols[self._stored : end], self._weights[self._stored : end] = rows, cols, weights
        self._stored, self._pending = end, []
        self._start_array = np.asarray(self._starts, dtype=np.int64)
        self._len_array = np.asarray(self._lens, dtype=np.int64)

    def _entries(self, blocks: np.ndarray) -> np.ndarray:
        lens = self._len_array[blocks]
        starts = self._start_array[blocks]
        offsets = np.cumsum(lens) - lens
        return np.arange(int(lens.sum()), dtype=np.int64) + np.repeat(starts - offsets, lens)

    def columns(self, blocks: np.ndarray) -> np.ndarray:
        """The column (successor node) ids of the given blocks, end to end."""
        self._flush()
        return self._cols[self._entries(blocks)]

    def matrix(self, blocks: np.ndarray, shape: tuple[int, int]) -> sparse.csr_matrix:
        """The sparse matrix holding the given blocks (duplicate entries summed)."""
        self._flush()
        idx = self._entries(blocks)
        return sparse.csr_matrix((self._weights[idx], (self._rows[idx], self._cols[idx])), shape=shape)


def _others(dist: Mapping[tuple[int, ...], float], i: int) -> dict[tuple[int, ...], float]:
    """The marginal of π's joint action over the agents other than i."""
    out: dict[tuple[int, ...], float] = {}
    for a, p in dist.items():
        rest = a[:i] + a[i + 1 :]
        out[rest] = out.get(rest, 0.0) + p
    return out


@dataclass
class _AgentSolution:
    on_policy: float
    best_response: float
    layers: list[np.ndarray]  # node ids reachable at t (sorted)
    q_values: list[np.ndarray] | None  # per t: (nodes of layers[t], |A_i|, |Q_i|)


def _solve_agent(
    graph: _PolicyGraph, rm: RewardMachine, i: int, n_actions: int, horizon: int, *, keep_q_values: bool = False,
    tick: Callable[[], None] = lambda: None,
) -> _AgentSolution:
    """J_i(π) and J_i(π₋ᵢ, br_i(π)) by the two-pass DP of the module docstring.

    Values are held for every node id (rows of nodes unreachable at t are never read); the step
    matrices are gathered from per-node blocks memoized across t, and reused as they are when a
    step's blocks equal the next step's.
    """
    # forward: the nodes reachable at each t under every action of i (π's support for the others)
    layers = [np.array([graph.root], dtype=np.int64)]
    dev_blocks: list[np.ndarray] = []
    for t in range(horizon):
        blocks = np.fromiter((graph.deviation_block(i, n_actions, nid, t) for nid in layers[t].tolist()), dtype=np.int64)
        dev_blocks.append(blocks)
        layers.append(np.unique(graph.dev_store.columns(blocks)))
        tick()

    n = len(graph.nodes)
    labels: dict[EnvState, int] = {}
    lab = np.empty(n, dtype=np.int64)
    for nid, (s, _) in enumerate(graph.nodes[:n]):
        value = labels.get(s)
        if value is None:
            value = labels[s] = rm.label(s)
        lab[nid] = value
    q_next = np.asarray(rm.table, dtype=np.int64)[:, lab].T  # (n, |Q|): δ(q, s)
    reward = np.asarray(rm.reward_table, dtype=np.float64)[:, lab].T  # (n, |Q|): r(q, s)

    v_on = reward.copy()  # V_H
    v_br = reward.copy()
    q_values: list[np.ndarray] | None = [np.empty(0)] * horizon if keep_q_values else None
    previous: tuple[np.ndarray, np.ndarray, Any, Any] | None = None
    for t in range(horizon - 1, -1, -1):
        on_blocks = np.fromiter((graph.on_policy_block(nid, t) for nid in layers[t].tolist()), dtype=np.int64)
        if previous is not None and np.array_equal(previous[0], on_blocks) and np.array_equal(previous[1], dev_blocks[t]):
            on, dev = previous[2], previous[3]  # the same step matrices as at t + 1 (typical once layers saturate)
        else:
            on = graph.on_store.matrix(on_blocks, (n, n))
            dev = graph.dev_store.matrix(dev_blocks[t], (n * n_actions, n))
            previous = (on_blocks, dev_blocks[t], on, dev)
        v_on = reward + np.take_along_axis(on @ v_on, q_next, axis=1)
        w = (dev @ v_br).reshape(n, n_actions, -1)
        qv = reward[:, None, :] + np.take_along_axis(w, np.broadcast_to(q_next[:, None, :], w.shape), axis=2)
        v_br = qv.max(axis=1)
        if q_values is not None:
            q_values[t] = qv[layers[t]]
        tick()
    return _AgentSolution(float(v_on[graph.root, rm.initial]), float(v_br[graph.root, rm.initial]), layers, q_values)


def exact_scores(
    game: Any, specs: Mapping[AgentID, Spec], policy: Any, *, horizon: int | None = None,
    on_progress: ProgressCallback | None = None,
) -> Evaluation:
    """Exact J_i, best-response values and ε_min of ``policy`` with the game's true model.

    Args:
        game: a game with ``transition_distribution`` (and ``initial_state`` or ``snapshot``).
        specs: one spec per agent.
        policy: any ``JointPolicy``.
        horizon: H (default ``game.horizon``).
        on_progress: called with ("exact evaluation", steps done, 2·n·H) (``marl_spec.progress``).

    Returns:
        An ``Evaluation`` with ``method="exact"`` and ``details["nodes"]``, the number of
        distinct (state, memory) nodes the DP visited.

    Raises:
        GameCapabilityError: the game has no true model.
        ValueError: specs that do not match the game's agents, or a policy for other agents.
        SpecError: a spec with predicates of another game (or failing on the first state).
        GameModelError: a ``transition_distribution`` that is not a probability distribution.
    """
    _require_model(game, "exact evaluation")
    check_game_and_specs(game, specs, "exact evaluation")
    check_policy(game, policy, "exact evaluation")
    agents, sizes = joint_actions_of(game)
    horizon = int(game.horizon if horizon is None else positive_int("horizon", horizon))
    graph = _PolicyGraph(game, policy)
    check_specs_on_state(specs, graph.nodes[graph.root][0])
    scores, brs = {}, {}
    tick = Steps(on_progress, "exact evaluation", 2 * len(agents) * horizon)
    for i, agent in enumerate(agents):
        sol = _solve_agent(graph, reward_machine(specs[agent]), i, sizes[i], horizon, tick=tick)
        scores[str(agent)], brs[str(agent)] = sol.on_policy, sol.best_response
    return Evaluation.of(scores, brs, "exact", details={"nodes": len(graph.nodes)})


# --- exact best-response *actions* (used by ``marl_spec.viz`` to replay a deviation) ---------


@dataclass
class BestResponse:
    """The exact best response br_i(π) of one agent, as action values per DP node.

    A node is ``(t, state, memory, q)``: the step t, the state s_t, the policy's memory
    having read s₀ … s_t, and q the agent's reward-machine state having read s₀ … s_{t−1}
    (the nodes of ``exact_scores``). ``values(t, state, memory, q)[a]`` is the probability that
    φ_i ends up satisfied when the agent plays ``a`` at the node and best-responds afterwards
    while the others keep drawing from the policy (whose memory sees the deviation).

    Attributes:
        agent: the deviating agent.
        index: its position in the joint action.
        value: J_i(π₋ᵢ, br_i(π)) from the initial node (equals ``exact_scores``' best_response).
        machine: the agent's reward machine (to track q along a rollout).
    """

    agent: str
    index: int
    value: float
    machine: RewardMachine
    _ids: dict[tuple[EnvState, Hashable], int]
    _layers: list[np.ndarray]
    _q_values: list[np.ndarray]

    def values(self, t: int, state: EnvState, memory: Hashable, q: int) -> tuple[float, ...]:
        """Q^br_t(n, q, ·): one value per action of the agent.

        Raises:
            KeyError: the node was not reachable (in the forward pass) under any deviation.
        """
        nid = self._ids.get((state, memory))
        layer = self._layers[t] if 0 <= t < len(self._q_values) else np.empty(0, dtype=np.int64)
        pos = int(np.searchsorted(layer, nid)) if nid is not None else len(layer)
        if pos >= len(layer) or layer[pos] != nid:
            raise KeyError((t, state, memory, q))
        return tuple(float(v) for v in self._q_values[t][pos, :, q])

    def action(self, t: int, state: EnvState, memory: Hashable, q: int, *, prefer: int | None = None,
               exclude: int | None = None, tolerance: float = 1e-12) -> int:
        """A best action at a node: ``prefer`` if it attains the maximum, else the smallest maximizer.

        With ``exclude``, the best action other than ``exclude`` (a forced deviation).

        Raises:
            KeyError: the node was not reachable (in the forward pass) under any deviation.
        """
        values = self.values(t, state, memory, q)
        candidates = [a for a in range(len(values)) if a != exclude] or list(range(len(values)))
        best = max(values[a] for a in candidates)
        if prefer is not None and prefer in candidates and values[prefer] >= best - tolerance:
            return prefer
        return next(a for a in candidates if values[a] >= best - tolerance)


def exact_best_response(game: Any, spec: Spec, policy: Any, agent: AgentID, *, horizon: int | None = None) -> BestResponse:
    """br_i(π) with the game's true model: the action values Q^br behind ``exact_scores``' best response.

    Args:
        game: a game with ``transition_distribution`` (and ``initial_state`` or ``snapshot``).
        spec: the agent's specification φ_i.
        policy: a ``JointPolicy``.
        agent: the deviating agent.
        horizon: H (default ``game.horizon``).

    Raises:
        GameCapabilityError: the game has no true model.
        ValueError: ``agent`` is not one of the game's agents.
    """
    _require_model(game, "exact best responses")
    agents, sizes = joint_actions_of(game)
    if agent not in agents:
        raise ValueError(f"unknown agent {agent!r}; agents are {list(agents)}")
    check_policy(game, policy, "exact best responses")
    i = list(agents).index(agent)
    rm = reward_machine(spec)
    horizon = int(game.horizon if horizon is None else horizon)
    graph = _PolicyGraph(game, policy)
    sol = _solve_agent(graph, rm, i, sizes[i], horizon, keep_q_values=True)
    assert sol.q_values is not None
    return BestResponse(str(agent), i, sol.best_response, rm, graph.ids, sol.layers, sol.q_values)
