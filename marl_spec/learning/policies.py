"""Policies of compositional RL (§6.4): edge policies and path policies.

``EdgePolicy`` is greedy on a Q-table with a fixed default action where it has no entry;
``PathPolicy`` (π_ρ of §6.4.3) runs the edge policies of a product-graph path one after
the other, its memory being (index z on the path, edge-monitor state). The joint-policy
interface both follow is ``marl_spec.policy``.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..graph.product import EdgeMonitor, EdgeStatus
from ..jsonio import from_jsonable, to_jsonable
from ..policy import INITIAL_MEMORY, register_policy
from ..policy_schema import check_policy_json, seal
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["EdgePolicy", "PathPolicy"]

@dataclass
class EdgePolicy:
    """π_e: greedy joint action per (state, monitor state); ``default`` where the table has none.

    Attributes:
        table: (state, monitor state) → joint-action index (greedy in the learned Q-table).
        default: the fixed default joint-action index.
        success: estimated Pr[ζ ⊨_B e] from its start distribution (edge-success rollouts).
    """

    table: dict[tuple[EnvState, tuple[int, ...]], int]
    default: int
    success: float = 0.0
    steps: int = 0
    feature_cache: dict[EnvState, int] = field(default_factory=dict, repr=False)

    def action(self, state: EnvState, monitor_state: tuple[int, ...]) -> int:
        """The greedy joint-action index at (state, monitor state), ``default`` where the table has no entry."""
        return self.table.get((state, monitor_state), self.default)


@register_policy
class PathPolicy:
    """π_ρ (§6.4.3): follow π_{e[z]} until the trajectory achieves e[z], then z ← z + 1.

    Memory ``(z, monitor_state)``; z = len(path) − 1 means the path is complete, after which
    the default joint action is played. A deterministic, finite-state joint policy.
    """

    json_type = "PathPolicy"
    memory_ignores_time = True
    """``next_memory`` does not depend on t (lets evaluators share work across time steps)."""

    def __init__(
        self,
        agents: Sequence[AgentID],
        joint_actions: Sequence[JointActionTuple],
        path: Sequence[tuple[int, ...]],
        monitors: Sequence[EdgeMonitor],
        edge_policies: Sequence[EdgePolicy],
        default: int,
        active: Sequence[AgentID] = (),
        feature_cache: list[dict[EnvState, int]] | None = None,
    ) -> None:
        self.agents = list(agents)
        self.joint_actions = [tuple(a) for a in joint_actions]
        self.path = [tuple(v) for v in path]
        self.monitors = list(monitors)
        self.edge_policies = list(edge_policies)
        self.default = default
        self.active = list(active)
        self._features = feature_cache if feature_cache is not None else [{} for _ in self.monitors]

    @property
    def num_edges(self) -> int:
        """Number of edges on the path (the last memory index means the path is complete)."""
        return len(self.monitors)

    def _bits(self, z: int, state: EnvState) -> int:
        cache = self._features[z]
        bits = cache.get(state)
        if bits is None:
            bits = self.monitors[z].features(state)
            cache[state] = bits
        return bits

    def _enter(self, z: int, state: EnvState) -> tuple[int, tuple[int, ...]]:
        """Start edge z at ``state``, moving on while edges are achieved at their first state."""
        while z < self.num_edges:
            m = self.monitors[z].start_bits(self._bits(z, state))
            if self.monitors[z].status(m) is not EdgeStatus.ACHIEVED:
                return z, m
            z += 1
        return z, ()

    def read_first(self, memory: Hashable, state: EnvState) -> tuple[int, tuple[int, ...]]:
        """The memory after reading ``state`` if ``memory`` is the initial memory."""
        if memory == INITIAL_MEMORY:
            return self._enter(0, state)
        return memory  # type: ignore[return-value]

    def initial_memory(self) -> Hashable:
        """The memory before s₀ has been read."""
        return INITIAL_MEMORY

    def action_index(self, memory: Hashable, state: EnvState) -> int:
        """The index (into ``joint_actions``) of the joint action played at (memory, state)."""
        z, m = self.read_first(memory, state)
        if z >= self.num_edges:
            return self.default
        return self.edge_policies[z].action(state, m)

    def action(self, memory: Hashable, state: EnvState) -> JointActionTuple:
        """The joint action played at (memory, state): the current edge's, or the default after the path."""
        return self.joint_actions[self.action_index(memory, state)]

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> dict[JointActionTuple, float]:
        """A point mass on ``action(memory, state)`` (path policies are deterministic)."""
        return {self.action(memory, state): 1.0}

    def advance(self, memory: Hashable, state: EnvState, next_state: EnvState) -> tuple[int, tuple[int, ...]]:
        """α: the memory after reading ``next_state`` (the action does not matter to π_ρ)."""
        return self.read_next(self.read_first(memory, state), next_state)

    def read_next(self, memory: Hashable, next_state: EnvState) -> tuple[int, tuple[int, ...]]:
        """α once s_t has been read (``memory`` is not the initial memory): the memory after
        reading s_{t+1} = ``next_state``, which is all α depends on then (so a rollout can
        tabulate it per (memory, s_{t+1}))."""
        z, m = memory  # type: ignore[misc]
        if z >= self.num_edges:
            return z, ()
        m = self.monitors[z].step_bits(m, self._bits(z, next_state))
        if self.monitors[z].status(m) is EdgeStatus.ACHIEVED:
            return self._enter(z + 1, next_state)
        return z, m

    def behaviour_key(self, memory: Hashable) -> Hashable:
        """A key equal for two memories (of this or another ``PathPolicy``) from which the two
        policies act alike: the same edge policies and monitors left on the path, the same
        monitor state and the same default action (``memory`` has read its state)."""
        z, m = memory  # type: ignore[misc]
        rest = tuple(map(id, self.edge_policies[z:])) + tuple(map(id, self.monitors[z:]))
        return rest, m, self.default

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Any, next_state: EnvState, t: int
    ) -> Hashable:
        """The memory after reading ``next_state`` (the joint action is not needed: see ``advance``)."""
        return self.advance(memory, state, next_state)

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        """The joint action ``{agent: action}`` (deterministic; ``rng`` is unused)."""
        return dict(zip(self.agents, self.action(memory, state)))

    def describe(self) -> str:
        """The path as ``vertex -> vertex ...`` with the active agents B."""
        return " -> ".join(str(v) for v in self.path) + f" (B={self.active})"

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (monitors with predicates as text, Q-table argmaxes); see ``marl_spec.policy_from_json``."""
        return seal({
            "type": self.json_type,
            "agents": list(self.agents),
            "joint_actions": [list(a) for a in self.joint_actions],
            "active": list(self.active),
            "path": [list(v) for v in self.path],
            "default": self.default,
            "edges": [
                {
                    "monitor": m.to_json(),
                    "success": e.success,
                    "table": [[to_jsonable(s), list(ms), a] for (s, ms), a in sorted(e.table.items(), key=repr)],
                }
                for m, e in zip(self.monitors, self.edge_policies)
            ],
        })

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any) -> PathPolicy:
        """A ``PathPolicy`` from ``to_json`` output.

        Args:
            data: the JSON object.
            predicates: the game, or its predicate registry, to re-resolve the stored predicate text.

        Raises:
            PolicyFormatError: malformed, of another format version or altered (names the JSON path).
            SpecError: a stored predicate does not parse against ``predicates``.
        """
        check_policy_json(data, predicates, expected="PathPolicy")
        monitors, edges = [], []
        for edge in data["edges"]:
            monitors.append(EdgeMonitor.from_json(edge["monitor"], predicates))
            table = {(from_jsonable(s), tuple(ms)): int(a) for s, ms, a in edge["table"]}
            edges.append(EdgePolicy(table=table, default=int(data["default"]), success=float(edge["success"])))
        return cls(
            data["agents"],
            [tuple(a) for a in data["joint_actions"]],
            [tuple(v) for v in data["path"]],
            monitors,
            edges,
            default=int(data["default"]),
            active=data["active"],
        )
