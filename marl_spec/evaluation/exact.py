"""Exact evaluation with the game's true model: J_i, br_i and ε_min by dynamic programming.

    J_i(π)   = Pr_{ζ ~ D_π}[ζ₀:H ⊨ φ_i]
    ε_min(π) = max_i  J_i(π₋ᵢ, br_i(π)) − J_i(π)

The DP for agent i runs over the *reachable* product nodes x = (s, m, q) — state, policy memory
and the reward-machine state q of φ_i having read s₀ … s_{t−1} — per step t:

    W_t(x, a)          = Σ_{s'} P(s' | s, a) V_{t+1}(x'),       x' = (s', next_memory(m, s, a, s', t), δ(q, s))
    V_t(x)             = r(q, s) + Σ_a π(a | m, s, t) W_t(x, a)
    Q^br_t(x, a_i)     = r(q, s) + Σ_{a₋ᵢ} π₋ᵢ(a₋ᵢ | m, s, t) W^br_t(x, (a_i, a₋ᵢ))
    V^br_t(x)          = max_{a_i} Q^br_t(x, a_i),             V_H(x) = V^br_H(x) = r(q, s_H)

with r the RM's reward (+1 entering, −1 leaving acceptance, Thm. 6.7) and δ its transition
(W^br: W with V^br). The best response of i maximizes over i's action at every node while the
others draw from the marginal of the policy's joint action distribution; the policy's memory
reads the actual joint action, so deviations trigger its punishments exactly as in play.

Only reachable (s, m, q) are built: a policy whose memory already tracks the machines (π ⋈ τ
does) has one q per (s, m), so the product costs nothing over the (s, m) nodes. A node whose q
is absorbing (δ(q, ·) = q, e.g. the rejecting sink) is reached but not expanded: its reward and
every later one are 0, so V = V^br = 0 there.

Two passes per agent. Forward: the product nodes reachable at each t under every action of i
and π's support for the others, and the rows (x, a) of a sparse step matrix T (row (x, a),
column x', entry P(s' | s, a)). Backward: W^br_t = T V^br_{t+1} and, on π's own rows only,
W_t = T_on V_{t+1} (two sparse products per step), then π's weights per node — gathered from
the distinct action distributions, not stored per node. For a policy whose memory ignores t
(``memory_ignores_time``) one T serves every step; otherwise each step has its own. The nodes
(s, m) and the policy's and model's answers are shared by the agents (``policy_graph``).

No sampler is involved and no simulator step is taken: this reads the true model, which
algorithms never do.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from ..errors import GameCapabilityError
from ..markov.protocols import ModelledGame, has_transition_model
from ..markov.sampler import joint_actions_of
from ..policy import JointPolicy
from ..progress import ProgressCallback, Steps
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..types import AgentID, EnvState
from ..validation import check_callback, check_game_and_specs, check_policy, check_specs_on_state, positive_int
from .policy_graph import Buffer, PolicyGraph, Table, initial_state, ranges
from .result import Evaluation

__all__ = ["BestResponse", "exact_best_response", "exact_scores", "initial_state"]

_CHUNK = 50_000
"""Rows built per batch (bounds the temporaries of a batch)."""


def _require_model(game: object, what: str) -> None:
    if not has_transition_model(game):
        raise GameCapabilityError(
            f"{what} needs transition_distribution(state, joint_action) (the true model); "
            f"{type(game).__name__} has none — use exact=False"
        )


class _Patterns:
    """Per distribution id, agent i's entries of a step: (a_i, joint id, weight) for the best
    response (weights from the marginal π₋ᵢ), (joint id, π(a)) on policy; flat arrays with a
    start and a length per id, extended as distributions appear."""

    def __init__(self, graph: PolicyGraph, i: int) -> None:
        self.graph, self.i = graph, i
        self.br_ai, self.br_joint, self.br_weight = Buffer(np.int64), Buffer(np.int64), Buffer(np.float64)
        self.br_start, self.br_len = Buffer(np.int64), Buffer(np.int64)
        self.on_joint, self.on_weight = Buffer(np.int64), Buffer(np.float64)
        self.on_start, self.on_len = Buffer(np.int64), Buffer(np.int64)

    def update(self) -> None:
        """Add the entries of the distributions met since the last update."""
        dists = self.graph.dists
        if self.br_len.size == len(dists):
            return
        i, n_actions, joints, ids = self.i, self.graph.sizes[self.i], self.graph.joints, self.graph.joint_ids
        br_ai, br_joint, br_weight, br_len, on_joint, on_weight, on_len = [], [], [], [], [], [], []
        for js, ps in dists[self.br_len.size :]:
            others: dict[tuple[int, ...], float] = {}
            for j, p in zip(js, ps):
                a = joints[j]
                rest = a[:i] + a[i + 1 :]
                others[rest] = others.get(rest, 0.0) + p
            for ai in range(n_actions):
                for rest, pr in others.items():
                    br_ai.append(ai)
                    br_joint.append(ids[rest[:i] + (ai,) + rest[i:]])
                    br_weight.append(pr)
            br_len.append(n_actions * len(others))
            on_joint.extend(js)
            on_weight.extend(ps)
            on_len.append(len(js))
        self.br_start.extend(self.br_ai.size + np.cumsum(br_len) - np.asarray(br_len))
        self.on_start.extend(self.on_joint.size + np.cumsum(on_len) - np.asarray(on_len))
        for buffer, values in ((self.br_ai, br_ai), (self.br_joint, br_joint), (self.br_weight, br_weight),
                               (self.br_len, br_len), (self.on_joint, on_joint), (self.on_weight, on_weight),
                               (self.on_len, on_len)):
            buffer.extend(values)


class _Rows:
    """The rows (x, a) of one step matrix T: their successor product nodes and probabilities,
    and which rows π's own joint actions use (``on``: the rows of the on-policy values)."""

    def __init__(self, n_joints: int) -> None:
        self.ids = Table(n_joints)  # (product node, joint id) → row
        self.start = Buffer(np.int64)
        self.length = Buffer(np.int64)
        self.cols = Buffer(np.int32)
        self.probs = Buffer(np.float64)
        self.on = np.zeros(0, dtype=bool)

    @property
    def count(self) -> int:
        return self.length.size

    def successors(self, rows: np.ndarray) -> np.ndarray:
        """The successor product nodes of ``rows``, end to end."""
        return self.cols.array[ranges(self.start.array[rows], self.length.array[rows])]

    def mark_on(self, rows: np.ndarray) -> None:
        if len(self.on) < self.count:
            self.on = np.concatenate([self.on, np.zeros(self.count - len(self.on), dtype=bool)])
        self.on[rows] = True

    def matrices(self, n_cols: int) -> tuple[sparse.csr_matrix, sparse.csr_matrix, np.ndarray]:
        """T (row (x, a), column x', entry P(s' | s, a)), its on-policy rows T_on, and each row's
        position in T_on (−1: none)."""
        small = self.cols.size < 2**31 and n_cols < 2**31
        indptr = np.zeros(self.count + 1, dtype=np.int32 if small else np.int64)
        np.cumsum(self.length.array, out=indptr[1:])
        cols = self.cols.array if small else self.cols.array.astype(np.int64)
        full = sparse.csr_matrix((self.probs.array, cols, indptr), shape=(self.count, n_cols), copy=False)
        on_rows = np.flatnonzero(self.on)
        position = np.full(self.count, -1, dtype=np.int64)
        position[on_rows] = np.arange(len(on_rows))
        return full, full[on_rows], position


@dataclass
class _AgentSolution:
    on_policy: float
    best_response: float
    layers: list[np.ndarray]  # product node ids reachable at t (sorted)
    q_values: list[np.ndarray] | None  # per t: (product nodes of layers[t], |A_i|), rewards included
    product: np.ndarray  # (node id, q) → product node id (−1: unreachable)


class _AgentDP:
    """The two-pass DP of the module docstring for one agent i.

    Product nodes whose q is absorbing (δ(q, ·) = q, e.g. the rejecting sink) are reached but never
    expanded: their reward and every later one is 0 (r = acc[δ(q, s)] − acc[q]), so V = V^br = 0.
    """

    def __init__(self, graph: PolicyGraph, rm: RewardMachine, i: int) -> None:
        self.graph, self.rm, self.i = graph, rm, i
        self.n_actions = graph.sizes[i]
        self.n_q = rm.num_states
        self.delta = np.asarray(rm.table, dtype=np.int64)
        self.absorbing = np.all(self.delta == np.arange(self.n_q)[:, None], axis=1)
        self.product = Table(self.n_q)  # (node id, q) → product node id
        self.x_node = Buffer(np.int64)
        self.x_q = Buffer(np.int64)
        self._labels = Buffer(np.int64)  # L(s) per state id
        self._patterns = _Patterns(graph, i)
        self._epochs: dict[int, _Rows] = {}
        root = self._product_ids(np.array([graph.root]), np.array([rm.initial]))
        self.root = int(root[0])

    def labels(self) -> np.ndarray:
        states = self.graph.states
        if self._labels.size < len(states):
            self._labels.extend([self.rm.label(s) for s in states[self._labels.size :]])
        return self._labels.array

    def _product_ids(self, nodes: np.ndarray, qs: np.ndarray) -> np.ndarray:
        table = self.product.ensure(self.graph.num_nodes)
        xid = table[nodes, qs].astype(np.int64)
        new = xid < 0
        if new.any():
            keys, inverse = np.unique(nodes[new] * self.n_q + qs[new], return_inverse=True)
            ids = np.arange(self.x_node.size, self.x_node.size + len(keys), dtype=np.int64)
            table[keys // self.n_q, keys % self.n_q] = ids
            self.x_node.extend(keys // self.n_q)
            self.x_q.extend(keys % self.n_q)
            xid[new] = ids[inverse]
        return xid

    def live(self, layer: np.ndarray) -> np.ndarray:
        """The product nodes of ``layer`` that are expanded (q not absorbing)."""
        return layer[~self.absorbing[self.x_q.array[layer]]]

    def step_entries(self, t: int, live: np.ndarray) -> tuple[np.ndarray, ...]:
        """π's entries at the nodes ``live``: (owner, a_i, weight, row) for the best response and
        (owner, weight, row) on policy, ``owner`` a position in ``live``, ``row`` one of T_t."""
        sig = self.graph.signatures(self.x_node.array[live], t)
        pat = self._patterns
        pat.update()
        positions = np.arange(len(live), dtype=np.int64)
        lens = pat.br_len.array[sig]
        owner = np.repeat(positions, lens)
        idx = ranges(pat.br_start.array[sig], lens)
        on_lens = pat.on_len.array[sig]
        on_owner = np.repeat(positions, on_lens)
        on_idx = ranges(pat.on_start.array[sig], on_lens)
        rows = self.rows(t, live[owner], pat.br_joint.array[idx])
        on_rows = self.rows(t, live[on_owner], pat.on_joint.array[on_idx])
        return owner, pat.br_ai.array[idx], pat.br_weight.array[idx], rows, on_owner, pat.on_weight.array[on_idx], on_rows

    def epoch(self, t: int) -> _Rows:
        """The rows of step t's matrix (one matrix for every t when the memory ignores t)."""
        key = 0 if self.graph.timeless else t
        epoch = self._epochs.get(key)
        if epoch is None:
            epoch = self._epochs[key] = _Rows(self.graph.n_joints)
        return epoch

    def rows(self, t: int, xs: np.ndarray, js: np.ndarray) -> np.ndarray:
        """The row of (x, a) in step t's matrix for each entry, built (with its successors) on first use."""
        graph, epoch = self.graph, self.epoch(t)
        row = epoch.ids.ensure(self.x_node.size)[xs, js]
        missing = row < 0
        if missing.any():
            keys = np.unique(xs[missing] * graph.n_joints + js[missing])
            for chunk in range(0, len(keys), _CHUNK):  # bounded temporaries
                self._add_rows(epoch, t, keys[chunk : chunk + _CHUNK])
            row = epoch.ids.array[xs, js]
        return row.astype(np.int64)

    def _add_rows(self, epoch: _Rows, t: int, keys: np.ndarray) -> None:
        """Rows (x, a) for keys x · |A| + a: successors x' = (n', δ(q, s)) and P(s' | s, a)."""
        graph = self.graph
        new_x, new_j = keys // graph.n_joints, keys % graph.n_joints
        nodes = self.x_node.array[new_x]
        lens, succ_nodes, probs = graph.successors(nodes, new_j, t)
        q_next = self.delta[self.x_q.array[new_x], self.labels()[graph.node_states()[nodes]]]
        cols = self._product_ids(succ_nodes, np.repeat(q_next, lens))
        first = epoch.count
        epoch.start.extend(epoch.cols.size + np.cumsum(lens) - lens)
        epoch.length.extend(lens)
        epoch.cols.extend(cols)
        epoch.probs.extend(probs)
        epoch.ids.ensure(self.x_node.size)[new_x, new_j] = np.arange(first, first + len(keys), dtype=np.int32)

    def forward(self, horizon: int, tick: Steps | None = None) -> list[np.ndarray]:
        """The product nodes reachable at t = 0 … H under every action of i and π's support for the
        others; builds the rows they use. With one matrix for all t, layer t + 1 is kept as a count
        of the entries of the rows in use, updated by the rows that enter or leave use."""
        layers = [np.array([self.root], dtype=np.int64)]
        count = np.zeros(0, dtype=np.int64)
        in_use = np.zeros(0, dtype=bool)
        for t in range(horizon):
            if tick is not None and t:
                tick()
            _, _, _, rows, _, _, on_rows = self.step_entries(t, self.live(layers[t]))
            epoch = self.epoch(t)
            epoch.mark_on(on_rows)
            if not self.graph.timeless:
                mark = np.zeros(self.x_node.size, dtype=bool)
                mark[epoch.successors(rows)] = True
                layers.append(np.flatnonzero(mark))
                continue
            now = np.zeros(epoch.count, dtype=bool)
            now[rows] = True
            in_use = np.concatenate([in_use, np.zeros(epoch.count - len(in_use), dtype=bool)])
            count = np.concatenate([count, np.zeros(self.x_node.size - len(count), dtype=np.int64)])
            entered, left = np.flatnonzero(now & ~in_use), np.flatnonzero(in_use & ~now)
            if len(entered):
                count += np.bincount(epoch.successors(entered), minlength=len(count))
            if len(left):
                count -= np.bincount(epoch.successors(left), minlength=len(count))
            in_use = now
            layers.append(np.flatnonzero(count))
        return layers

    def solve(self, horizon: int, *, keep_q_values: bool = False, tick: Steps | None = None) -> _AgentSolution:
        n_actions = self.n_actions
        layers = self.forward(horizon, tick)
        if tick is not None:
            tick()  # the forward pass's last step
        # backward: W_t = T V_{t+1} (best response) and T_on V_{t+1} (on policy), then π's weights per node
        n_x = self.x_node.size
        labels = self.labels()[self.graph.node_states()[self.x_node.array]]
        reward = np.asarray(self.rm.reward_table, dtype=np.float64)[self.x_q.array, labels]
        v_on, v_br = reward.copy(), reward.copy()  # V_H
        q_values: list[np.ndarray] | None = [np.empty(0)] * horizon if keep_q_values else None
        matrices: dict[int, tuple[sparse.csr_matrix, sparse.csr_matrix, np.ndarray]] = {}
        for t in range(horizon - 1, -1, -1):
            key = 0 if self.graph.timeless else t
            if key not in matrices:
                matrices = {key: self.epoch(t).matrices(n_x)}  # one step's matrices held at a time
            full, on_policy, position = matrices[key]
            w_br, w_on = full @ v_br, on_policy @ v_on
            live = self.live(layers[t])
            owner, ai, weight, rows, on_owner, on_weight, on_rows = self.step_entries(t, live)
            size = len(live)
            qv = np.bincount(owner * n_actions + ai, weights=weight * w_br[rows], minlength=size * n_actions)
            qv = reward[live, None] + qv.reshape(size, n_actions)
            v_br[live] = qv.max(axis=1)
            v_on[live] = reward[live] + np.bincount(on_owner, weights=on_weight * w_on[position[on_rows]], minlength=size)
            if q_values is not None:
                layer = layers[t]
                full_qv = np.zeros((len(layer), n_actions))  # absorbing q: every value is 0
                full_qv[np.searchsorted(layer, live)] = qv
                q_values[t] = full_qv
            if tick is not None:
                tick()
        return _AgentSolution(
            float(v_on[self.root]), float(v_br[self.root]), layers, q_values, self.product.ensure(self.graph.num_nodes)[: self.graph.num_nodes]
        )


def exact_scores(
    game: ModelledGame, specs: Mapping[AgentID, Spec], policy: JointPolicy, *, horizon: int | None = None,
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
    check_callback("on_progress", on_progress)
    agents, _ = joint_actions_of(game)
    horizon = int(game.horizon if horizon is None else positive_int("horizon", horizon))
    graph = PolicyGraph(game, policy, horizon, lumped=True)
    check_specs_on_state(specs, graph.states[0])
    scores, brs = {}, {}
    tick = Steps(on_progress, "exact evaluation", 2 * len(agents) * horizon)
    for i, agent in enumerate(agents):
        sol = _AgentDP(graph, reward_machine(specs[agent]), i).solve(horizon, tick=tick)
        scores[str(agent)], brs[str(agent)] = sol.on_policy, sol.best_response
    return Evaluation.of(scores, brs, "exact", details={"nodes": graph.num_nodes})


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
    _graph: PolicyGraph
    _product: np.ndarray
    _layers: list[np.ndarray]
    _q_values: list[np.ndarray]

    def values(self, t: int, state: EnvState, memory: Hashable, q: int) -> tuple[float, ...]:
        """Q^br_t(n, q, ·): one value per action of the agent (all 0 once q is absorbing, e.g. the
        rejecting sink: nothing the agent does changes φ_i's fate any more).

        Raises:
            KeyError: the node was not reachable (in the forward pass) under any deviation.
        """
        if 0 <= t < len(self._q_values) and 0 <= q < self.machine.num_states and bool(np.all(self.machine.table[q] == q)):
            return (0.0,) * self._q_values[t].shape[1]
        nid = self._graph.node_id(state, memory)
        x = int(self._product[nid, q]) if nid is not None and 0 <= q < self._product.shape[1] else -1
        layer = self._layers[t] if 0 <= t < len(self._q_values) else np.empty(0, dtype=np.int64)
        pos = int(np.searchsorted(layer, x))
        if x < 0 or pos >= len(layer) or layer[pos] != x:
            raise KeyError((t, state, memory, q))
        return tuple(float(v) for v in self._q_values[t][pos])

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


def exact_best_response(
    game: ModelledGame, spec: Spec, policy: JointPolicy, agent: AgentID, *, horizon: int | None = None
) -> BestResponse:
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
    agents, _ = joint_actions_of(game)
    if agent not in agents:
        raise ValueError(f"unknown agent {agent!r}; agents are {list(agents)}")
    check_policy(game, policy, "exact best responses")
    i = list(agents).index(agent)
    rm = reward_machine(spec)
    horizon = int(game.horizon if horizon is None else horizon)
    graph = PolicyGraph(game, policy, horizon)
    sol = _AgentDP(graph, rm, i).solve(horizon, keep_q_values=True)
    assert sol.q_values is not None
    return BestResponse(str(agent), i, sol.best_response, rm, graph, sol.product, sol.layers, sol.q_values)
