"""The planned joint policy: a deterministic, finite-state, time-dependent plan over M̃ × ℛ⃗.

A plan node is (t, s, q⃗, option) of the promise-keeping planner (``search.planner``); the policy's
memory is the index of the current node, so the memory has read s₀ … s_t and the plan may depend
on t and on every agent's reward-machine state. Successors M̃ never produced lead to ``OFF_PLAN``,
where the default joint action is played.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np

from ..jsonio import from_jsonable, to_jsonable
from ..policy import INITIAL_MEMORY, register_policy
from ..policy_schema import check_policy_json, primitives, register_schema, seal
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["PlannedPolicy", "OFF_PLAN"]

OFF_PLAN = -1
"""Memory of a planned policy that has left its plan (a successor M̃ never produced)."""


@register_policy
class PlannedPolicy:
    """A deterministic, finite-state, time-dependent joint policy: a plan over nodes of M̃ × ℛ⃗.

    Memory: the index of the current plan node (after reading s_t), or ``OFF_PLAN`` once a
    successor outside the plan was read, after which the default joint action is played.
    Node k holds (t, s, joint-action index, successors {s' → node}).
    """

    json_type = "PlannedPolicy"
    memory_ignores_time = True
    """``next_memory`` does not read t (the node index already encodes it)."""

    def __init__(
        self,
        agents: Sequence[AgentID],
        joint_actions: Sequence[JointActionTuple],
        nodes: Sequence[tuple[int, EnvState, int, dict[EnvState, int]]],
        default: int = 0,
        description: str = "",
    ) -> None:
        self.agents = list(agents)
        self.joint_actions = [tuple(a) for a in joint_actions]
        self.nodes = [(int(t), s, int(a), dict(succ)) for t, s, a, succ in nodes]
        self.default = int(default)
        self.description = description
        self.active: list[AgentID] = []

    @property
    def num_nodes(self) -> int:
        """Number of plan nodes (t, s, q⃗, option) reached by the plan in M̃."""
        return len(self.nodes)

    def initial_memory(self) -> Hashable:
        """The memory before s₀ has been read."""
        return INITIAL_MEMORY

    def read_first(self, memory: Hashable, state: EnvState) -> int:
        """The memory after reading ``state`` when ``memory`` is the initial memory."""
        if memory == INITIAL_MEMORY:
            return 0 if self.nodes and self.nodes[0][1] == state else OFF_PLAN
        return memory  # type: ignore[return-value]

    def action_index(self, memory: Hashable, state: EnvState) -> int:
        """The joint-action index the plan plays at (memory, state); the default off the plan."""
        k = self.read_first(memory, state)
        if k == OFF_PLAN:
            return self.default
        return self.nodes[k][2]

    def action(self, memory: Hashable, state: EnvState) -> JointActionTuple:
        """The joint action played at (memory, state)."""
        return self.joint_actions[self.action_index(memory, state)]

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> dict[JointActionTuple, float]:
        """A point mass on ``action(memory, state)`` (planned policies are deterministic)."""
        return {self.action(memory, state): 1.0}

    def advance(self, memory: Hashable, state: EnvState, next_state: EnvState) -> int:
        """The memory after reading ``next_state`` (the plan node's successor, or ``OFF_PLAN``)."""
        k = self.read_first(memory, state)
        if k == OFF_PLAN:
            return OFF_PLAN
        return self.nodes[k][3].get(next_state, OFF_PLAN)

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
        """Plain JSON, compact: the distinct states once, then the nodes as parallel arrays
        (``t``, ``state`` index, joint-action index) and their successors as flat arrays with offsets."""
        index: dict[EnvState, int] = {}

        def sid(state: EnvState) -> int:
            k = index.get(state)
            if k is None:
                k = index[state] = len(index)
            return k

        ts, ss, acts, offsets, succ_state, succ_node = [], [], [], [0], [], []
        for t, state, a, succ in self.nodes:
            ts.append(t)
            ss.append(sid(state))
            acts.append(a)
            for s2, k in succ.items():
                succ_state.append(sid(s2))
                succ_node.append(k)
            offsets.append(len(succ_node))
        return seal({
            "type": self.json_type,
            "agents": list(self.agents),
            "joint_actions": [list(a) for a in self.joint_actions],
            "default": self.default,
            "description": self.description,
            "states": [to_jsonable(s) for s in index],
            "t": ts, "state": ss, "action": acts,
            "succ_offsets": offsets, "succ_state": succ_state, "succ_node": succ_node,
        })

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any = None) -> PlannedPolicy:
        """A ``PlannedPolicy`` from ``to_json`` output (``predicates`` is not needed).

        Raises:
            PolicyFormatError: malformed (the arrays disagree, or name an action, a state or a node
                that does not exist), of another format version or altered; names the JSON path.
        """
        check_policy_json(data, predicates, expected="PlannedPolicy")
        joint = [tuple(int(x) for x in a) for a in data["joint_actions"]]
        states = [from_jsonable(s) for s in data["states"]]
        ts, ss, acts = data["t"], data["state"], data["action"]
        offsets, succ_state, succ_node = data["succ_offsets"], data["succ_state"], data["succ_node"]
        n = len(ts)
        nodes = [
            (int(ts[k]), states[int(ss[k])], int(acts[k]),
             {states[int(succ_state[e])]: int(succ_node[e]) for e in range(int(offsets[k]), int(offsets[k + 1]))})
            for k in range(n)
        ]
        return cls(data["agents"], joint, nodes, default=int(data["default"]), description=str(data.get("description", "")))


def _check_planned_policy(data: Any, path: str, facts: tuple[Any, Any, Any]) -> None:
    """The schema of ``PlannedPolicy.to_json`` (registered with ``policy_schema``)."""
    c = primitives()
    d = c.obj(data, path, ("agents", "joint_actions", "default", "description", "states", "t", "state", "action",
                           "succ_offsets", "succ_state", "succ_node"))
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
    for i, s in enumerate(states):
        c.state(s, f"{path}.states[{i}]")
    ts = c.list(d["t"], f"{path}.t")
    nodes = len(ts)
    for name, values, high in (("t", ts, None if horizon is None else horizon), ("state", d["state"], len(states)),
                               ("action", d["action"], len(joint))):
        c.list(values, f"{path}.{name}", nodes)
        for i, v in enumerate(values):
            c.int(v, f"{path}.{name}[{i}]", 0, high)
    offsets = c.list(d["succ_offsets"], f"{path}.succ_offsets", nodes + 1)
    last = 0
    for i, v in enumerate(offsets):
        c.int(v, f"{path}.succ_offsets[{i}]", last)
        last = v
    if offsets[0] != 0:
        raise c.fail(f"{path}.succ_offsets[0]", "0", offsets[0])
    for name, values, high in (("succ_state", d["succ_state"], len(states)), ("succ_node", d["succ_node"], nodes)):
        c.list(values, f"{path}.{name}", offsets[-1])
        for i, v in enumerate(values):
            c.int(v, f"{path}.{name}[{i}]", 0, high)


register_schema("PlannedPolicy", _check_planned_policy, deterministic=True)
