"""What the baselines share: a joint policy over (t, state, reward-machine states) and one result type.

Both baselines of §6.7.2 act on the product of the game with the agents' reward machines:
NVI (Alg. 7) returns a time-dependent policy σ_t(s, q₁ … q_n), MAQRM (Alg. 8) a stationary
greedy one. ``TimedPolicy`` is that policy in the ``JointPolicy`` interface, so the same
evaluators (``marl_spec.evaluate``), JSON files and harness read every algorithm's output.

Memory convention (the one of ``marl_spec.learning.policies``): the memory is the tuple of RM
states *before* reading the current state (``INITIAL_MEMORY`` before s₀, which stands for
(q₀¹ … q₀ⁿ)); ``action_distribution(m, s_t, t)`` looks up the key (t, s_t, q) and
``next_memory`` advances every machine by one state: q' = δ(q, s_t).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import __version__
from ..learning.policies import INITIAL_MEMORY, sample_from
from ..nash.reward_machine import RewardMachine
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["TimedPolicy", "BaselineResult"]

Key = tuple[int | None, EnvState, tuple[int, ...]]


class TimedPolicy:
    """σ(t, s, q) → distribution over joint actions; the ``default`` joint action off the table.

    Args:
        agents: agent order of the joint-action tuples.
        machines: one reward machine per agent (same order), defining the memory q.
        table: (t, s, q) → {joint action: probability}; with ``timed=False`` keys use t = None.
        default: the joint action played where the table has no entry.
        timed: whether the table depends on t (NVI) or not (MAQRM).
    """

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
        self._labels: list[dict[EnvState, int]] = [{} for _ in self.machines]

    def initial_memory(self) -> Hashable:
        return INITIAL_MEMORY

    def rm_states(self, memory: Hashable) -> tuple[int, ...]:
        """(q₁ … q_n) before reading the current state."""
        return self._initial if memory == INITIAL_MEMORY else memory  # type: ignore[return-value]

    def _advance(self, qs: tuple[int, ...], state: EnvState) -> tuple[int, ...]:
        out = []
        for rm, q, cache in zip(self.machines, qs, self._labels):
            lab = cache.get(state)
            if lab is None:
                lab = cache[state] = rm.label(state)
            out.append(int(rm.table[q, lab]))
        return tuple(out)

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> Mapping[JointActionTuple, float]:
        key = (t if self.timed else None, state, self.rm_states(memory))
        dist = self.table.get(key)
        return dist if dist is not None else {self.default: 1.0}

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Any, next_state: EnvState, t: int
    ) -> Hashable:
        return self._advance(self.rm_states(memory), state)

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        return dict(zip(self.agents, sample_from(self.action_distribution(memory, state, t), rng)))

    def to_json(self) -> dict[str, Any]:
        from ..policy_schema import seal
        from ..results import to_jsonable

        return seal({
            "type": "TimedPolicy",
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
    def from_json(cls, data: Mapping[str, Any], predicates: Any) -> "TimedPolicy":
        from ..nash.reward_machine import reward_machine
        from ..policy_schema import check_policy_json
        from ..results import from_jsonable
        from ..spec.parser import parse_spec

        check_policy_json(data, predicates, expected="TimedPolicy")
        machines = [reward_machine(parse_spec(text, predicates)) for text in data["specs"]]
        table = {
            (None if t is None else int(t), from_jsonable(s), tuple(int(x) for x in q)): {
                tuple(int(x) for x in a): float(p) for a, p in dist
            }
            for t, s, q, dist in data["table"]
        }
        return cls(data["agents"], machines, table, tuple(data["default"]), timed=bool(data["timed"]))


@dataclass
class BaselineResult:
    """What a baseline returns (the fields the harness and ``SearchResult`` share).

    Attributes:
        algorithm: "nvi" or "maqrm".
        found: whether the algorithm produced a policy it stands behind (NVI: an equilibrium of
            every step game was found; MAQRM: always True, it makes no equilibrium claim).
        status: "ok" or "no-equilibrium".
        policy: the joint policy (a ``TimedPolicy``) or None.
        welfare: mean of ``scores``.
        scores: the algorithm's own estimate of J_i (NVI: value on the estimated model; MAQRM:
            Monte Carlo with the learned greedy policy).
        samples: simulator steps, per phase and ``total``.
    """

    algorithm: str
    found: bool
    status: str
    policy: Any
    welfare: float
    scores: dict[str, float]
    samples: dict[str, int]
    wall_time: float
    cpu_time: float
    config: dict[str, Any]
    seed: int | None
    stats: dict[str, Any] = field(default_factory=dict)
    game: str = ""
    specs: dict[str, str] = field(default_factory=dict)

    def to_json(self, *, include_policy: bool = True) -> dict[str, Any]:
        data = {f: getattr(self, f) for f in self.__dataclass_fields__ if f != "policy"}
        data["version"] = __version__
        data["policy"] = self.policy.to_json() if (include_policy and self.policy is not None) else None
        return data

    def summary(self) -> str:
        lines = [f"{self.algorithm}: {self.status}", f"welfare: {self.welfare:.3f}"]
        for agent, v in self.scores.items():
            lines.append(f"  {agent}: J={v:.3f}")
        lines.append(f"samples: {self.samples.get('total', 0) / 1e6:.3f}M; time: {self.wall_time:.1f}s wall, {self.cpu_time:.1f}s CPU")
        return "\n".join(lines)
