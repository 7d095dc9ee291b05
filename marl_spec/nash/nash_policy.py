"""π ⋈ τ: a path policy with punishment strategies (§6.5.1, Fig. 6.5).

Every agent follows π while nobody has deviated. Once agent j is the earliest deviator
(ties: the smallest index), the others play τ[j], keyed by the punishment-game state
(t, s, q_j) with q_j j's reward-machine state before reading s. The deviator's own
component keeps following π (any choice would do: a deviation is by definition off π).

The coalition's min-max strategy is a distribution over the punishers' *joint* actions,
so a mixed punishment is correlated among the punishers (they share the random draw, e.g.
a common seed). Where a pure coalition action attains the min-max value it is used, and
``all_pure`` says whether every punishment is pure (then π ⋈ τ is an ordinary Nash
equilibrium in independent strategies).

Memory: ``(path memory, (q_1, …, q_n), deviator)`` with deviator −1 while nobody has
deviated; the path memory has read s₀ … s_t, the q's have read s₀ … s_{t−1} (so they are
exactly the punishment game's q at time t).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np

from ..jsonio import from_jsonable, to_jsonable
from ..policy import (
    INITIAL_MEMORY, DeterministicPolicy, PunishedMemory, as_tuple, policy_from_json, register_policy, sample_from,
)
from ..policy_schema import check_policy_json, seal
from ..spectrl.parser import parse_spec
from ..spectrl.reward_machine import JointLabeller, RewardMachine, reward_machine
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["NashPolicy"]

Punishment = Mapping[tuple[int, EnvState, int], Mapping[tuple[int, ...], float]]


@register_policy
class NashPolicy:
    """The joint policy π ⋈ τ returned by HIGHNASHSEARCH.

    Args:
        path_policy: π, the accepted candidate (a path policy π_ρ, or any ``DeterministicPolicy``).
        machines: ℛ_i per agent (in ``agents`` order), to track q_i.
        punishments: τ[j] per agent j: (t, state, q_j) → distribution over the coalition's
            joint actions (tuples over the other agents, in order). States outside the table
            (never reached in the estimated model) fall back to the coalition's part of π.
    """

    json_type = "NashPolicy"
    memory_ignores_time = True
    """``next_memory`` does not depend on t (lets evaluators share work across time steps)."""

    def __init__(self, path_policy: DeterministicPolicy, machines: Sequence[RewardMachine], punishments: Sequence[Punishment]):
        self.path_policy = path_policy
        self.agents: list[AgentID] = list(path_policy.agents)
        self.machines = list(machines)
        self.punishments = [dict(p) for p in punishments]
        self._labeller = JointLabeller(self.machines)
        self._forget = path_policy.punished_memory if isinstance(path_policy, PunishedMemory) else None
        self._qs_memo: dict[tuple[tuple[int, ...], EnvState], tuple[int, ...]] = {}
        self._last: tuple[Any, Any, tuple[Any, ...]] | None = None  # _step's last (memory, state) and its facts

    @property
    def all_pure(self) -> bool:
        """Whether every punishment strategy is a pure (point-mass) coalition action."""
        return all(len(dist) == 1 for table in self.punishments for dist in table.values())

    def initial_memory(self) -> Hashable:
        """The memory before s₀ has been read (nobody has deviated yet)."""
        return INITIAL_MEMORY

    def _resolve(self, memory: Hashable, state: EnvState) -> tuple[Any, tuple[int, ...], int]:
        if memory == INITIAL_MEMORY:
            return self.path_policy.read_first(INITIAL_MEMORY, state), tuple(rm.initial for rm in self.machines), -1
        return memory  # type: ignore[return-value]

    def _qs_after(self, qs: tuple[int, ...], state: EnvState) -> tuple[int, ...]:
        key = (qs, state)
        out = self._qs_memo.get(key)
        if out is None:
            out = self._qs_memo[key] = self._labeller.advance(qs, state)
        return out

    def deviator(self, memory: Hashable) -> AgentID | None:
        """The earliest deviator recorded in ``memory`` (None while nobody has deviated)."""
        if memory == INITIAL_MEMORY:
            return None
        dev = memory[2]  # type: ignore[index]
        return None if dev < 0 else self.agents[dev]

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> dict[JointActionTuple, float]:
        """The distribution over joint actions (tuples in ``agents`` order) at (memory, state, t).

        While nobody has deviated this is a point mass on π's joint action. Once agent j has
        deviated, the others play τ[j] at (t, state, q_j) — a distribution over their joint actions,
        correlated among them when mixed — and j's own entry stays π's (it is ignored anyway).

        Args:
            memory: the policy memory (``initial_memory()`` at t = 0, then ``next_memory``'s result).
            state: the current snapshot s_t.
            t: the current step, 0 ≤ t < H.

        Returns:
            ``{joint action tuple: probability}``.

        """
        pm, qs, dev = self._resolve(memory, state)
        plan = self.path_policy.action(pm, state)
        if dev < 0:
            return {plan: 1.0}
        dist = self.punishments[dev].get((t, state, qs[dev]))
        if dist is None:
            return {plan: 1.0}
        out: dict[JointActionTuple, float] = {}
        for coalition, prob in dist.items():
            joint = list(coalition)
            joint.insert(dev, plan[dev])
            key = tuple(joint)
            out[key] = out.get(key, 0.0) + prob
        return out

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Mapping[AgentID, int] | Sequence[int], next_state: EnvState, t: int
    ) -> Hashable:
        """The memory after (s_t, a_t, s_{t+1}); records the first agent whose action differs from π's.

        Args:
            memory: the memory at step t.
            state: s_t.
            joint_action: a_t as played (a dict agent → action or a tuple in ``agents`` order).
            next_state: s_{t+1}.
            t: the step t.

        Returns:
            The new memory; ``deviator(new memory)`` names the deviator from then on
            (ties among simultaneous deviators go to the smallest agent index). Once someone
            has deviated, π's own memory stops advancing (it is only consulted, frozen, where
            τ has no entry: states the estimated model never reached), so punishment depends
            on (t, s, q_j) alone, as in the punishment game of Thm. 6.8. A π with the optional
            ``punished_memory(memory)`` replaces its frozen memory by that (a time-dependent
            plan has nothing sensible to say once off its run).

        """
        pm, qs_next, dev = self._step(memory, state, joint_action)
        if dev >= 0:  # punishing: π's memory is frozen where the deviation happened
            return pm, qs_next, dev
        return self.path_policy.advance(pm, state, next_state), qs_next, dev

    def next_memories(
        self, memory: Hashable, state: EnvState, joint_action: Mapping[AgentID, int] | Sequence[int],
        next_states: Sequence[EnvState], t: int,
    ) -> list[Hashable]:
        """``next_memory`` for several next states of one (memory, state, joint action) at once.

        Exact evaluators call this once per (node, joint action) instead of once per successor:
        whether someone deviated does not depend on s_{t+1}, only π's own advance does.
        """
        pm, qs_next, dev = self._step(memory, state, joint_action)
        if dev >= 0:
            return [(pm, qs_next, dev)] * len(next_states)
        return [(self.path_policy.advance(pm, state, s2), qs_next, dev) for s2 in next_states]

    def reward_machine_state(self, memory: Hashable, j: int) -> int:
        """q_j as ``memory`` has read it: ℛ_j's state before reading the current state."""
        if memory == INITIAL_MEMORY:
            return self.machines[j].initial
        return int(memory[1][j])  # type: ignore[index]

    def lumped_next_memories(
        self, memory: Hashable, state: EnvState, joint_action: Sequence[int], next_states: Sequence[EnvState], t: int,
    ) -> list[Hashable]:
        """``next_memories`` with the memories that no one-deviator value tells apart made one.

        Once j has deviated, τ[j] reads (t, s, q_j) and π's frozen memory only, so the other
        agents' reward-machine states are set to 0 there: their values, for j's deviation bound
        and j's best response alike, are the same however the others' q's stand (the bounds on an
        agent's own J follow π alone, where nobody deviates). Used by the certificate's robust
        DP, whose nodes (s, m) would otherwise multiply by Π_{i≠j} |Q_i| after each deviation.
        """
        pm, qs_next, dev = self._step(memory, state, joint_action)
        if dev >= 0:
            lumped = tuple(q if i == dev else 0 for i, q in enumerate(qs_next))
            return [(pm, lumped, dev)] * len(next_states)
        return [(self.path_policy.advance(pm, state, s2), qs_next, dev) for s2 in next_states]

    def _step(
        self, memory: Hashable, state: EnvState, joint_action: Mapping[AgentID, int] | Sequence[int]
    ) -> tuple[Any, tuple[int, ...], int]:
        """(π's memory, every q after reading s_t, the earliest deviator or −1) — all but π's
        advance on s_{t+1}, which is the same for every next state."""
        last = self._last
        if last is not None and last[0] is memory and last[1] is state:  # the rows of one node come together
            pm, qs_next, dev, plan = last[2]
        else:
            pm, qs, dev = self._resolve(memory, state)
            plan = self.path_policy.action(pm, state) if dev < 0 else None
            qs_next = self._qs_after(qs, state)
            self._last = (memory, state, (pm, qs_next, dev, plan))
        if dev < 0:
            actual = joint_action if type(joint_action) is tuple else as_tuple(self.agents, joint_action)
            if actual != plan:
                dev = next(i for i, (a, b) in enumerate(zip(actual, plan)) if a != b)  # type: ignore[arg-type]
            if dev >= 0 and self._forget is not None:
                pm = self._forget(pm)
        return pm, qs_next, dev

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        """Draw one joint action at (memory, state, t) with ``rng``: ``{agent: action}``.

        Every agent must use the same draw when a punishment is mixed (the punishers' randomness
        is shared); passing one generator for the whole joint action does exactly that.

        """
        return dict(zip(self.agents, sample_from(self.action_distribution(memory, state, t), rng)))

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (π, specs as text, punishment tables); see ``marl_spec.policy_from_json``."""
        return seal({
            "type": self.json_type,
            "path_policy": self.path_policy.to_json(),
            "specs": [str(rm.spec) for rm in self.machines],
            "punishments": [
                [[t, to_jsonable(s), q, [[list(c), p] for c, p in dist.items()]] for (t, s, q), dist in sorted(table.items(), key=repr)]
                for table in self.punishments
            ],
            "all_pure": self.all_pure,
        })

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any) -> NashPolicy:
        """A ``NashPolicy`` from ``to_json`` output.

        Args:
            data: the JSON object.
            predicates: the game, or its predicate registry, to re-resolve specs and predicates.

        Raises:
            PolicyFormatError: malformed, of another format version or altered (names the JSON path).
            SpecError: a stored spec or predicate does not parse against ``predicates``.
        """
        check_policy_json(data, predicates, expected="NashPolicy")
        path = policy_from_json(data["path_policy"], predicates)
        machines = [reward_machine(parse_spec(text, predicates)) for text in data["specs"]]
        punishments = [
            {(int(t), from_jsonable(s), int(q)): {tuple(c): float(p) for c, p in dist} for t, s, q, dist in table}
            for table in data["punishments"]
        ]
        return cls(path, machines, punishments)
