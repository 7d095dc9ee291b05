"""The planned joint policy: a deterministic, finite-state, time-dependent plan over M̃ × ℛ⃗.

A plan node is (t, s, q⃗, option) of the promise-keeping planner (``search.planner``); the policy's
memory is the plan node's id, so the memory has read s₀ … s_t and the plan may depend on t and on
every agent's reward-machine state.

The plan is stored as tables, not as one successor map per node. A plan node's successors all
share the machine states q⃗' = δ(q⃗, L(s)) (stored as ``next_q``), so after reading s' the plan is
at the node (t + 1, s', q⃗') with option 0, unless the plan node lists an *exception* s' → option
(where the planner's knapsack promised a child more). Nodes: one row per (t, s, q⃗) of the plan
(its option 0's joint action, or −1 if it has none), plus the few plan nodes with another option.
Successors outside the plan's nodes lead to ``OFF_PLAN``, where the default joint action is played.

JSON (``plan_version`` 2; version 1 stored every node's successor map): ``states`` (the distinct
snapshots), ``root``, the node rows ``node_offsets`` (rows of layer t: ``node_offsets[t]`` …
``node_offsets[t+1] − 1``), ``node_state``, ``node_q``, ``node_next_q``, ``node_action``; the other
options ``extra_node``, ``extra_option``, ``extra_action``; the exceptions ``exception_plan``,
``exception_state``, ``exception_option``. Plan ids: node rows first, then the extras.
"""

from __future__ import annotations

import json
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..jsonio import from_jsonable, to_jsonable
from ..policy import INITIAL_MEMORY, register_policy
from ..policy_schema import check_policy_json, primitives, register_schema, seal
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["IndexedPlan", "PlannedPolicy", "PlanTables", "OFF_PLAN", "PLAN_VERSION"]

OFF_PLAN = -1
"""Memory of a planned policy that has left its plan (a successor outside the plan's nodes)."""
PLAN_VERSION = 2
"""Version of the PlannedPolicy tables (1: one successor map per node)."""


@dataclass
class PlanTables:
    """The plan's tables (see the module docstring); plain lists of ints, as in the JSON."""

    states: list[EnvState]
    root: int
    node_offsets: list[int]
    node_state: list[int]
    node_q: list[int]
    node_next_q: list[int]
    node_action: list[int]
    extra_node: list[int] = field(default_factory=list)
    extra_option: list[int] = field(default_factory=list)
    extra_action: list[int] = field(default_factory=list)
    exception_plan: list[int] = field(default_factory=list)
    exception_state: list[int] = field(default_factory=list)
    exception_option: list[int] = field(default_factory=list)

    @classmethod
    def arrays(cls) -> list[str]:
        """The names of the integer arrays."""
        return [f.name for f in fields(cls) if f.name not in ("states", "root")]


@register_policy
class PlannedPolicy:
    """A deterministic, finite-state, time-dependent joint policy: a plan over nodes of M̃ × ℛ⃗.

    Memory: the id of the current plan node (after reading s_t), or ``OFF_PLAN`` once a successor
    outside the plan was read, after which the default joint action is played.
    """

    json_type = "PlannedPolicy"
    memory_ignores_time = True
    """``next_memory`` does not read t (the plan node already encodes it)."""

    def __init__(
        self,
        agents: Sequence[AgentID],
        joint_actions: Sequence[JointActionTuple],
        tables: PlanTables,
        default: int = 0,
        description: str = "",
    ) -> None:
        self.agents = list(agents)
        self.joint_actions = [tuple(a) for a in joint_actions]
        self.tables = tables
        self.default = int(default)
        self.description = description
        self.active: list[AgentID] = []
        tb = tables
        offsets = np.asarray(tb.node_offsets, dtype=np.int64)
        self._layer = np.repeat(np.arange(len(offsets) - 1, dtype=np.int64), np.diff(offsets))
        self._node_of = list(range(len(tb.node_state))) + list(tb.extra_node)  # plan id → its node row
        self._action = list(tb.node_action) + list(tb.extra_action)
        self._successor_maps: list[dict[EnvState, int]] | None = None  # built when ``advance`` first needs them
        self._exceptions = self._exception_maps()
        root = self._node_of[tb.root] if self._action[tb.root] >= 0 else None
        self._root_state = tb.states[tb.node_state[root]] if root is not None else None

    def _exception_maps(self) -> dict[int, dict[EnvState, int]]:
        """Per plan id with exceptions: successor state → the plan id they name (``OFF_PLAN``: a node or
        option the plan does not have). A node row is found by its (t, s, q⃗) (the last row if one were
        repeated), in one sorted search."""
        tb, layer = self.tables, self._layer
        exceptions: dict[int, dict[EnvState, int]] = {}
        if not tb.exception_plan:
            return exceptions
        rows = len(tb.node_state)
        extra = {(node, o): rows + k for k, (node, o) in enumerate(zip(tb.extra_node, tb.extra_option))}
        node_state, node_q = np.asarray(tb.node_state, dtype=np.int64), np.asarray(tb.node_q, dtype=np.int64)
        next_q = np.asarray(tb.node_next_q, dtype=np.int64)
        n_s, n_q = len(tb.states), int(max(node_q.max(initial=0), next_q.max(initial=0))) + 1
        at_row = np.asarray(self._node_of, dtype=np.int64)[np.asarray(tb.exception_plan, dtype=np.int64)]
        exception_state = np.asarray(tb.exception_state, dtype=np.int64)
        if rows and len(tb.node_offsets) * n_s * n_q < 2**62:  # (t, s, q⃗) as one int64 key
            key = (layer * n_s + node_state) * n_q + node_q
            order = np.argsort(key, kind="stable")
            ordered = key[order]
            want = ((layer[at_row] + 1) * n_s + exception_state) * n_q + next_q[at_row]
            pos = np.maximum(np.searchsorted(ordered, want, side="right") - 1, 0)
            found = np.where(ordered[pos] == want, order[pos], -1).tolist()
        else:
            node_at = {k: i for i, k in enumerate(zip(layer.tolist(), tb.node_state, tb.node_q))}
            found = [node_at.get((int(layer[i]) + 1, s, tb.node_next_q[i]), -1)
                     for i, s in zip(at_row.tolist(), tb.exception_state)]
        for k, s, o, node in zip(tb.exception_plan, tb.exception_state, tb.exception_option, found):
            exceptions.setdefault(k, {})[tb.states[s]] = OFF_PLAN if node < 0 else extra.get((node, o), OFF_PLAN)
        return exceptions

    def _successors(self) -> list[dict[EnvState, int]]:
        """Per plan id: successor state → the plan id of its option 0 (without the exceptions), the maps
        shared by every plan id whose successors are in the same (layer, q⃗')."""
        if self._successor_maps is None:
            tb, layer = self.tables, self._layer.tolist()
            by_layer_q: dict[tuple[int, int], dict[EnvState, int]] = {}
            for k, (t, s, q, a) in enumerate(zip(layer, tb.node_state, tb.node_q, tb.node_action)):
                if a >= 0:
                    by_layer_q.setdefault((t, q), {})[tb.states[s]] = k
            empty: dict[EnvState, int] = {}
            self._successor_maps = [by_layer_q.get((layer[i] + 1, tb.node_next_q[i]), empty) for i in self._node_of]
        return self._successor_maps

    @property
    def num_nodes(self) -> int:
        """Number of plan nodes (t, s, q⃗, option)."""
        return sum(1 for a in self._action if a >= 0)

    def initial_memory(self) -> Hashable:
        """The memory before s₀ has been read."""
        return INITIAL_MEMORY

    def read_first(self, memory: Hashable, state: EnvState) -> int:
        """The memory after reading ``state`` when ``memory`` is the initial memory."""
        if memory == INITIAL_MEMORY:
            return self.tables.root if self._root_state is not None and state == self._root_state else OFF_PLAN
        return memory  # type: ignore[return-value]

    def action_index(self, memory: Hashable, state: EnvState) -> int:
        """The joint-action index the plan plays at (memory, state); the default off the plan."""
        k = self.read_first(memory, state)
        if k == OFF_PLAN:
            return self.default
        return self._action[k]

    def action(self, memory: Hashable, state: EnvState) -> JointActionTuple:
        """The joint action played at (memory, state)."""
        return self.joint_actions[self.action_index(memory, state)]

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> dict[JointActionTuple, float]:
        """A point mass on ``action(memory, state)`` (planned policies are deterministic)."""
        return {self.action(memory, state): 1.0}

    def advance(self, memory: Hashable, state: EnvState, next_state: EnvState) -> int:
        """The memory after reading ``next_state``: the plan node (t + 1, s', q⃗', option), or ``OFF_PLAN``."""
        k = memory if memory.__class__ is int else self.read_first(memory, state)
        if k == OFF_PLAN:
            return OFF_PLAN
        exceptions = self._exceptions.get(k)  # type: ignore[call-overload]
        if exceptions is not None:
            target = exceptions.get(next_state)
            if target is not None:
                return target
        return self._successors()[k].get(next_state, OFF_PLAN)  # type: ignore[index]

    def indexed(self, states: Sequence[EnvState]) -> IndexedPlan:
        """σ and α over integer memory ids and the indices of ``states`` (``DeterministicPolicy``'s
        optional capability, read by ``nash.punishment.support_graph``)."""
        return IndexedPlan(self, states)

    def punished_memory(self, memory: Hashable) -> int:
        """The memory kept once somebody deviated (π ⋈ τ): ``OFF_PLAN``, since a time-dependent plan's
        node says nothing about later steps; where τ has no entry the default action is played."""
        return OFF_PLAN

    def next_memory(self, memory: Hashable, state: EnvState, joint_action: Any, next_state: EnvState, t: int) -> Hashable:
        """The memory after (s_t, a_t, s_{t+1}); the joint action is not needed (see ``advance``)."""
        return self.advance(memory, state, next_state)

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        """The joint action ``{agent: action}`` (deterministic; ``rng`` is unused)."""
        return dict(zip(self.agents, self.action(memory, state)))

    def describe(self) -> str:
        """One line: what the plan was optimized for and its size."""
        return f"planned: {self.description} ({self.num_nodes} plan nodes)"

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: the tables as integer arrays (module docstring), sealed."""
        tb = self.tables
        return seal({
            "type": self.json_type,
            "plan_version": PLAN_VERSION,
            "agents": list(self.agents),
            "joint_actions": [list(a) for a in self.joint_actions],
            "default": self.default,
            "description": self.description,
            "states": [to_jsonable(s) for s in tb.states],
            "root": tb.root,
            **{name: list(getattr(tb, name)) for name in PlanTables.arrays()},
        })

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any = None) -> PlannedPolicy:
        """A ``PlannedPolicy`` from ``to_json`` output (``predicates`` is not needed).

        Raises:
            PolicyFormatError: malformed (the arrays disagree, or name an action, a state or a node
                that does not exist), of another format or plan version, or altered; names the JSON path.
        """
        check_policy_json(data, predicates, expected="PlannedPolicy")
        joint = [tuple(int(x) for x in a) for a in data["joint_actions"]]
        tables = PlanTables(
            states=[from_jsonable(s) for s in data["states"]], root=int(data["root"]),
            **{name: [int(v) for v in data[name]] for name in PlanTables.arrays()},
        )
        return cls(data["agents"], joint, tables, default=int(data["default"]), description=str(data.get("description", "")))


class IndexedPlan:
    """A ``PlannedPolicy``'s σ and α in array operations, over the state indices of ``states`` (e.g.
    M̃'s) and integer memory ids: id 0 is ``OFF_PLAN``, id k + 1 the plan node k. The same answers as
    ``read_first``, ``action_index`` and ``advance``, for many memories at once."""

    def __init__(self, policy: PlannedPolicy, states: Sequence[EnvState]) -> None:
        tb = policy.tables
        pos = {x: i for i, x in enumerate(tb.states)}
        self._width = n_s = len(tb.states)
        self._plan_state = np.array([pos.get(x, -1) for x in states], dtype=np.int64)  # index → plan state, −1: none
        rows = len(tb.node_state)
        offsets = np.asarray(tb.node_offsets, dtype=np.int64)
        layer = np.repeat(np.arange(len(offsets) - 1, dtype=np.int64), np.diff(offsets))
        node_state = np.asarray(tb.node_state, dtype=np.int64)
        node_q = np.asarray(tb.node_q, dtype=np.int64)
        next_q = np.asarray(tb.node_next_q, dtype=np.int64)
        action = np.asarray(tb.node_action, dtype=np.int64)
        node_of = np.concatenate([np.arange(rows, dtype=np.int64), np.asarray(tb.extra_node, dtype=np.int64)])
        n_q = int(max(node_q.max(initial=0), next_q.max(initial=0))) + 1
        self.num_memories = len(node_of) + 1
        self._action = np.concatenate([[policy.default], action, np.asarray(tb.extra_action, dtype=np.int64)])
        has = action >= 0  # option 0 of (t, s, q⃗): where a plan node's successors land, by (layer, q⃗', s')
        key = (layer[has] * n_q + node_q[has]) * n_s + node_state[has]
        order = np.argsort(key)
        self._succ_key, self._succ_id = key[order], np.flatnonzero(has)[order] + 1
        bound = (len(offsets) + 1) * n_q * n_s  # every key α looks up is below this
        self._succ_table: np.ndarray | None = None  # key → memory id (0: none), where that table is small
        if bound <= 16 * len(key) + 2**16:
            self._succ_table = np.zeros(bound, dtype=np.int64)
            self._succ_table[self._succ_key] = self._succ_id
        self._prefix = np.concatenate([[-1], (layer[node_of] + 1) * n_q + next_q[node_of]])  # per memory id
        exc_key, exc_id = [], []
        for k, targets in policy._exceptions.items():
            for x, target in targets.items():
                exc_key.append((k + 1) * n_s + pos[x])
                exc_id.append(target + 1)
        order = np.argsort(np.asarray(exc_key, dtype=np.int64))
        self._exc_key = np.asarray(exc_key, dtype=np.int64)[order]
        self._exc_id = np.asarray(exc_id, dtype=np.int64)[order]
        root_ok = policy._root_state is not None
        self._root = (int(tb.root) + 1, pos[policy._root_state]) if root_ok else (0, -1)

    def memory(self, mid: int) -> int:
        """The policy memory of id ``mid`` (a plan node id, or ``OFF_PLAN``)."""
        return int(mid) - 1

    def first(self, s: int) -> int:
        """The memory id after reading state index ``s`` first (``read_first``)."""
        root, root_state = self._root
        return root if root_state >= 0 and self._plan_state[s] == root_state else 0

    def action(self, m: np.ndarray, s: np.ndarray) -> np.ndarray:
        """σ's joint-action index per (memory id, state index) (``action_index``; it ignores s)."""
        return self._action[m]

    def advance(self, m: np.ndarray, s: np.ndarray, s2: np.ndarray) -> np.ndarray:
        """α: the memory id after reading state index ``s2`` (``advance``)."""
        ps2 = self._plan_state[s2]
        out = np.zeros(len(m), dtype=np.int64)
        on = np.flatnonzero((m > 0) & (ps2 >= 0))
        lookups = [(self._succ_key, self._succ_id, self._prefix[m[on]] * self._width + ps2[on]),
                   (self._exc_key, self._exc_id, m[on] * self._width + ps2[on])]
        if self._succ_table is not None:  # option 0's successors by table, the same ids as the search
            out[on] = self._succ_table[lookups.pop(0)[2]]
        for keys, ids, want in lookups:
            if len(keys) == 0:
                continue
            at = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
            hit = keys[at] == want
            out[on[hit]] = ids[at[hit]]  # exceptions come second: they override option 0
        return out


def _ints(c: Any, values: Any, path: str, length: int | None, low: int, high: int | None) -> list[int]:
    """A list of ints in [low, high) (booleans refused), checked in bulk; the first bad entry is named."""
    c.list(values, path, length)
    if all(type(v) is int for v in values) and (not values or (min(values) >= low and (high is None or max(values) < high))):
        return values  # type: ignore[no-any-return]
    for i, v in enumerate(values):
        c.int(v, f"{path}[{i}]", low, high)
    return values  # type: ignore[no-any-return]


def _unique_rows(c: Any, columns: Sequence[Sequence[int]], path: str, what: str) -> None:
    """Each row of the parallel ``columns`` once (a repeated row would make a successor ambiguous)."""
    seen: set[tuple[int, ...]] = set()
    for k, row in enumerate(zip(*columns)):
        if row in seen:
            raise c.fail(f"{path}[{k}]", f"each {what} once", list(row))
        seen.add(row)


def _check_planned_policy(data: Any, path: str, facts: tuple[Any, Any, Any]) -> None:
    """The schema of ``PlannedPolicy.to_json`` (registered with ``policy_schema``)."""
    c = primitives()
    if isinstance(data, Mapping) and data.get("plan_version") != PLAN_VERSION:
        got = data.get("plan_version", 1 if "succ_node" in data else None)
        raise c.fail(
            f"{path}.plan_version", f"PlannedPolicy tables of version {PLAN_VERSION} (rerun the search to write them)", got
        )
    d = c.obj(data, path, ("agents", "joint_actions", "default", "description", "states", "root", *PlanTables.arrays()))
    agents = c.agents(d["agents"], f"{path}.agents", facts[0])
    n, sizes, horizon = len(agents), facts[1], facts[2]
    joint = c.list(d["joint_actions"], f"{path}.joint_actions")
    if not joint:
        raise c.fail(f"{path}.joint_actions", "a non-empty list", joint)
    for i, a in enumerate(joint):
        c.actions(a, f"{path}.joint_actions[{i}]", sizes, n)
    c.int(d["default"], f"{path}.default", 0, len(joint))
    if not isinstance(d["description"], str):
        raise c.fail(f"{path}.description", "a string", d["description"])
    states = c.list(d["states"], f"{path}.states")
    seen: set[str] = set()
    for i, s in enumerate(states):
        c.state(s, f"{path}.states[{i}]")
        text = json.dumps(s)
        if text in seen:
            raise c.fail(f"{path}.states[{i}]", "each state once", s)
        seen.add(text)
    offsets = _ints(c, d["node_offsets"], f"{path}.node_offsets", None, 0, None)
    if not offsets or offsets[0] != 0 or any(b < a for a, b in zip(offsets, offsets[1:])):
        raise c.fail(f"{path}.node_offsets", "non-decreasing row offsets from 0", offsets)
    if horizon is not None and len(offsets) - 1 > horizon:
        raise c.fail(f"{path}.node_offsets", f"at most H + 1 = {horizon + 1} offsets", len(offsets))
    rows = offsets[-1]
    _ints(c, d["node_state"], f"{path}.node_state", rows, 0, len(states))
    _ints(c, d["node_q"], f"{path}.node_q", rows, 0, None)
    _ints(c, d["node_next_q"], f"{path}.node_next_q", rows, 0, None)
    _ints(c, d["node_action"], f"{path}.node_action", rows, -1, len(joint))
    layer = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets)).tolist()
    _unique_rows(c, (layer, d["node_state"], d["node_q"]), f"{path}.node_state", "(t, state, q) node")
    extra = len(_ints(c, d["extra_node"], f"{path}.extra_node", None, 0, rows))
    _ints(c, d["extra_option"], f"{path}.extra_option", extra, 1, None)
    _ints(c, d["extra_action"], f"{path}.extra_action", extra, 0, len(joint))
    _unique_rows(c, (d["extra_node"], d["extra_option"]), f"{path}.extra_node", "(node, option)")
    ids = rows + extra
    root = c.int(d["root"], f"{path}.root", 0, ids)
    root_layer = layer[root] if root < rows else layer[d["extra_node"][root - rows]]
    if root_layer != 0:
        raise c.fail(f"{path}.root", "a plan node of layer 0", root)
    exceptions = len(_ints(c, d["exception_plan"], f"{path}.exception_plan", None, 0, ids))
    _ints(c, d["exception_state"], f"{path}.exception_state", exceptions, 0, len(states))
    _ints(c, d["exception_option"], f"{path}.exception_option", exceptions, 1, None)
    _unique_rows(c, (d["exception_plan"], d["exception_state"]), f"{path}.exception_plan", "(plan node, successor)")


register_schema("PlannedPolicy", _check_planned_policy, deterministic=True)
