"""Finite-state joint policies: the interface every algorithm returns and every evaluator reads.

A ``JointPolicy`` has a memory that carries everything it needs. Convention (the same as
the reward machines'): ``initial_memory()`` has read nothing; ``action_distribution(m, s_t, t)``
reads s_t (when m is the initial memory) and returns a distribution over joint actions
(tuples in ``agents`` order); ``next_memory(m, s_t, a_t, s_{t+1}, t)`` is the memory having
read s₀ … s_{t+1}. An outside evaluator can therefore compute exact values by dynamic
programming over (state, memory, t).

``EdgePolicy`` is greedy on a Q-table with a fixed default action where it has no entry;
``PathPolicy`` (π_ρ of §6.4.3) runs the edge policies of a product-graph path one after
the other, its memory being (index z on the path, edge-monitor state).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..graph.product import EdgeMonitor, EdgeStatus
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["INITIAL_MEMORY", "EdgePolicy", "JointPolicy", "PathPolicy"]

INITIAL_MEMORY: tuple[Any, ...] = ("init",)
"""The memory of a policy that has read nothing yet."""


@runtime_checkable
class JointPolicy(Protocol):
    """A finite-state joint policy (the interface of the HIGHNASHSEARCH issue).

    Optional, read by the exact evaluator (``marl_spec.exact``) to share work: a class attribute
    ``memory_ignores_time = True`` when ``next_memory`` does not depend on t, and a method
    ``next_memories(memory, state, joint_action, next_states, t) -> list`` returning
    ``[next_memory(memory, state, joint_action, s2, t) for s2 in next_states]`` faster.
    """

    agents: list[AgentID]

    def initial_memory(self) -> Hashable:
        """The memory before anything has been read."""
        ...

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> Mapping[JointActionTuple, float]:
        """The distribution over joint actions (tuples in ``agents`` order) after reading s_t = ``state``."""
        ...

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Mapping[AgentID, int] | Sequence[int], next_state: EnvState, t: int
    ) -> Hashable:
        """The memory after reading s_t, the joint action a_t and s_{t+1}."""
        ...

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        """One joint action ``{agent: action}`` drawn from ``action_distribution`` with ``rng``."""
        ...

    def to_json(self) -> dict[str, Any]:
        """Plain JSON that ``marl_spec.policy_from_json`` reads back."""
        ...


def as_tuple(agents: Sequence[AgentID], joint_action: Mapping[AgentID, int] | Sequence[int]) -> JointActionTuple:
    """A joint action as a tuple in ``agents`` order (accepts a dict or a sequence)."""
    if isinstance(joint_action, Mapping):
        return tuple(int(joint_action[a]) for a in agents)
    return tuple(int(a) for a in joint_action)


def sample_from(dist: Mapping[JointActionTuple, float], rng: np.random.Generator) -> JointActionTuple:
    """One joint action drawn from ``dist`` with ``rng`` (no draw when it is a point mass)."""
    items = list(dist.items())
    if len(items) == 1:
        return items[0][0]
    probs = np.array([p for _, p in items])
    k = int(rng.choice(len(items), p=probs / probs.sum()))
    return items[k][0]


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


class PathPolicy:
    """π_ρ (§6.4.3): follow π_{e[z]} until the trajectory achieves e[z], then z ← z + 1.

    Memory ``(z, monitor_state)``; z = len(path) − 1 means the path is complete, after which
    the default joint action is played. A deterministic, finite-state joint policy.
    """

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
        z, m = self.read_first(memory, state)
        if z >= self.num_edges:
            return z, ()
        m = self.monitors[z].step_bits(m, self._bits(z, next_state))
        if self.monitors[z].status(m) is EdgeStatus.ACHIEVED:
            return self._enter(z + 1, next_state)
        return z, m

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
        from ..results import path_policy_to_json

        return path_policy_to_json(self)
