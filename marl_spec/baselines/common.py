"""What the baselines share: a joint policy over (t, state, reward-machine states) and one result type.

Both baselines of §6.7.2 act on the product of the game with the agents' reward machines:
NVI (Alg. 7) returns a time-dependent policy σ_t(s, q₁ … q_n), MAQRM (Alg. 8) a stationary
greedy one. ``TimedPolicy`` is that policy in the ``JointPolicy`` interface, so the same
evaluators (``marl_spec.evaluate``), JSON files and harness read every algorithm's output.

Memory convention (the one of ``marl_spec.policy``): the memory is the tuple of RM
states *before* reading the current state (``INITIAL_MEMORY`` before s₀, which stands for
(q₀¹ … q₀ⁿ)); ``action_distribution(m, s_t, t)`` looks up the key (t, s_t, q) and
``next_memory`` advances every machine by one state: q' = δ(q, s_t).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..jsonio import from_jsonable, to_jsonable
from ..policy import INITIAL_MEMORY, register_policy, sample_from
from ..policy_schema import check_policy_json, seal
from ..run_result import RunResult
from ..spectrl.parser import parse_spec
from ..spectrl.reward_machine import JointLabeller, RewardMachine, reward_machine
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["TimedPolicy", "BaselineResult"]

Key = tuple[int | None, EnvState, tuple[int, ...]]


@register_policy
class TimedPolicy:
    """σ(t, s, q) → distribution over joint actions; the ``default`` joint action off the table.

    Args:
        agents: agent order of the joint-action tuples.
        machines: one reward machine per agent (same order), defining the memory q.
        table: (t, s, q) → {joint action: probability}; with ``timed=False`` keys use t = None.
        default: the joint action played where the table has no entry.
        timed: whether the table depends on t (NVI) or not (MAQRM).
    """

    json_type = "TimedPolicy"
    memory_ignores_time = True
    """``next_memory`` does not depend on t (lets evaluators share work across time steps)."""

    def __init__(
        self,
        agents: Sequence[AgentID],
        machines: Sequence[RewardMachine],
        table: Mapping[Key, Mapping[JointActionTuple, float]],
        default: JointActionTuple,
        *,
        timed: bool = True,
    ) -> None:
        self.agents = list(agents)
        self.machines = list(machines)
        self.table = dict(table)
        self.default = tuple(int(a) for a in default)
        self.timed = bool(timed)
        self._initial = tuple(rm.initial for rm in self.machines)
        self._labeller = JointLabeller(self.machines)

    def initial_memory(self) -> Hashable:
        return INITIAL_MEMORY

    def rm_states(self, memory: Hashable) -> tuple[int, ...]:
        """(q₁ … q_n) before reading the current state."""
        return self._initial if memory == INITIAL_MEMORY else memory  # type: ignore[return-value]

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> Mapping[JointActionTuple, float]:
        key = (t if self.timed else None, state, self.rm_states(memory))
        dist = self.table.get(key)
        return dist if dist is not None else {self.default: 1.0}

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Any, next_state: EnvState, t: int
    ) -> Hashable:
        return self._labeller.advance(self.rm_states(memory), state)

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        return dict(zip(self.agents, sample_from(self.action_distribution(memory, state, t), rng)))

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (specs as text, the table), sealed; see ``marl_spec.policy_from_json``."""
        return seal({
            "type": self.json_type,
            "agents": list(self.agents),
            "specs": [str(rm.spec) for rm in self.machines],
            "timed": self.timed,
            "default": list(self.default),
            "table": [
                [t, to_jsonable(s), list(q), [[list(a), float(p)] for a, p in dist.items()]]
                for (t, s, q), dist in self.table.items()
            ],
        })

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any) -> TimedPolicy:
        """A ``TimedPolicy`` from ``to_json`` output (specs re-parsed against ``predicates``).

        Raises:
            PolicyFormatError: malformed, of another format version or altered (names the JSON path).
        """
        check_policy_json(data, predicates, expected="TimedPolicy")
        machines = [reward_machine(parse_spec(text, predicates)) for text in data["specs"]]
        table = {
            (None if t is None else int(t), from_jsonable(s), tuple(int(x) for x in q)): {
                tuple(int(x) for x in a): float(p) for a, p in dist
            }
            for t, s, q, dist in data["table"]
        }
        return cls(data["agents"], machines, table, tuple(data["default"]), timed=bool(data["timed"]))


@dataclass(kw_only=True)
class BaselineResult(RunResult):
    """What a baseline returns (``RunResult``'s fields).

    Attributes:
        algorithm: "nvi" or "maqrm".
        found: whether the algorithm produced a policy it stands behind (NVI: an equilibrium of
            every step game was found; MAQRM: always True, it makes no equilibrium claim).
        policy: the joint policy (a ``TimedPolicy``) or None.
        scores: the algorithm's own estimate of J_i (NVI: value on the estimated model; MAQRM:
            Monte Carlo with the learned greedy policy).
    """

    def summary(self) -> str:
        lines = [f"{self.algorithm}: {self.status}", f"welfare: {self.welfare:.3f}"]
        for agent, v in self.scores.items():
            lines.append(f"  {agent}: J={v:.3f}")
        if "step_game_solver" in self.stats:
            lines.append(f"step games: {self.stats['step_game_solver']}; by method {self.stats.get('by_method', {})}")
        lines.append(f"samples: {self.samples.get('total', 0) / 1e6:.3f}M; time: {self.wall_time:.1f}s wall, {self.cpu_time:.1f}s CPU")
        return "\n".join(lines)
