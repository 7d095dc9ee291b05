"""One episode s₀ … s_H of a memoryful joint policy: the rollout loop every Monte-Carlo estimate,
learned best response and replay runs (§6.7's J_i estimates, Alg. 3's EstimatePolicyWelfare).

The loop owns the order of events and nothing else: at every t = 0 … H the state s_t is read
(reward machines advance on it), and for t < H the joint action a_t is chosen, the simulator
steps to s_{t+1} and the policy's memory reads (s_t, a_t, s_{t+1}). It draws no random numbers
itself: what is random (the policy's choice, the simulator) comes from the callbacks, so a
caller's draws are exactly the ones it makes, in the order above.

``joint_policy_actor`` and ``deterministic_actor`` turn the two policy interfaces of
``marl_spec.policy`` into the loop's ``act`` / ``next_memory``.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any

import numpy as np

from ..policy import DeterministicPolicy, JointPolicy
from ..types import EnvState, JointActionTuple

__all__ = ["Act", "NextMemory", "play_episode", "joint_policy_actor", "deterministic_actor"]

Act = Callable[[int, EnvState, Hashable], tuple[JointActionTuple, Hashable]]
"""``act(t, s_t, memory) -> (a_t, memory)``: the joint action at s_t and the memory it was chosen
with (a policy may update its memory on reading s_t before acting)."""
NextMemory = Callable[[Hashable, EnvState, JointActionTuple, EnvState, int], Hashable]
"""``next_memory(memory, s_t, a_t, s_{t+1}, t) -> memory``."""


def play_episode(
    start: EnvState,
    memory: Hashable,
    horizon: int,
    *,
    act: Act,
    step: Callable[[EnvState, JointActionTuple], EnvState],
    next_memory: NextMemory,
    read: Callable[[int, EnvState, Hashable], Any] | None = None,
    stop: Callable[[], bool] | None = None,
) -> tuple[int, EnvState, Hashable]:
    """Play s₀ = ``start`` … s_H: ``read(t, s_t, memory)`` at every t ≤ H, then for t < H
    ``act``, ``step`` (the simulator: s_{t+1} from s_t and a_t) and ``next_memory``.

    ``stop()`` is asked after every step; True ends the episode there (a step budget ran out).

    Returns:
        (t, s_t, memory) of the last state reached (t = H unless ``stop`` ended the episode).
    """
    s, mem = start, memory
    for t in range(horizon + 1):
        if read is not None:
            read(t, s, mem)
        if t == horizon:
            return t, s, mem
        a, mem = act(t, s, mem)
        s2 = step(s, a)
        mem = next_memory(mem, s, a, s2, t)
        s = s2
        if stop is not None and stop():
            return t + 1, s, mem
    return horizon, s, mem  # (only for horizon < 0: no state is read)


def joint_policy_actor(policy: JointPolicy, rng: np.random.Generator) -> tuple[Act, NextMemory]:
    """``act``/``next_memory`` of a ``JointPolicy``: a_t drawn by ``policy.sample(memory, s_t, t, rng)``
    (a tuple in the policy's agent order)."""

    def act(t: int, s: EnvState, mem: Hashable) -> tuple[JointActionTuple, Hashable]:
        return tuple(policy.sample(mem, s, t, rng).values()), mem

    return act, policy.next_memory


def deterministic_actor(
    policy: DeterministicPolicy, joint_actions: Sequence[JointActionTuple]
) -> tuple[Act, NextMemory]:
    """``act``/``next_memory`` of a ``DeterministicPolicy``: the memory reads s_t first
    (``read_first``), then a_t = ``joint_actions[action_index]``; ``advance`` reads s_{t+1}."""
    read_first, action_index, advance = policy.read_first, policy.action_index, policy.advance

    def act(t: int, s: EnvState, mem: Hashable) -> tuple[JointActionTuple, Hashable]:
        mem = read_first(mem, s)
        return joint_actions[action_index(mem, s)], mem

    def next_memory(mem: Hashable, s: EnvState, a: JointActionTuple, s2: EnvState, t: int) -> Hashable:
        return advance(mem, s, s2)

    return act, next_memory
