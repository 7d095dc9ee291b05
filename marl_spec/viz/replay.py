"""Replay of a joint policy in its game (the data behind a rendered rollout).

``rollout`` replays a ``JointPolicy`` for H steps (optionally with one agent deviating: its
exact best response from ``marl_spec.evaluation.exact_best_response`` or a fixed action),
recording states, joint actions, each agent's satisfaction status and when the policy's
punishment started (``NashPolicy.deviator``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..evaluation import exact_best_response
from ..markov.episode import play_episode
from ..markov.protocols import RestorableGame
from ..policy import JointPolicy, ReportsDeviator
from ..spectrl.reward_machine import reward_machine
from ..types import AgentID, EnvState
from ..validation import check_seed
from .common import resolve_agent

__all__ = ["Rollout", "check_deviation", "rollout", "SATISFIED", "VIOLATED", "PENDING", "NOT_SATISFIED"]

SATISFIED = "satisfied"
VIOLATED = "violated"
PENDING = "not yet"
NOT_SATISFIED = "not satisfied"


@dataclass(frozen=True)
class Rollout:
    """One replayed trajectory s₀ … s_H of a joint policy.

    Attributes:
        agents: the agents, in joint-action order.
        states: s₀ … s_H.
        actions: a₀ … a_{H−1} (tuples in ``agents`` order; the deviator's entry is what it played).
        planned: the policy's own joint action at each step (differs from ``actions`` where the
            deviator deviated).
        status: per state s_t, agent → ``SATISFIED`` / ``VIOLATED`` / ``PENDING`` for the prefix s₀ … s_t.
        punished: per state s_t, the deviator the policy has detected so far (None before).
        deviator: the agent that deviated in this replay (None for an on-policy replay).
        deviation_step: the first step at which it departed from the policy.
        mode: ``"policy"``, ``"best-response"`` or ``"action <a>"``.
        seed: the replay's seed.
    """

    agents: tuple[AgentID, ...]
    states: tuple[EnvState, ...]
    actions: tuple[tuple[int, ...], ...]
    planned: tuple[tuple[int, ...], ...]
    status: tuple[dict[str, str], ...]
    punished: tuple[AgentID | None, ...]
    deviator: AgentID | None = None
    deviation_step: int | None = None
    mode: str = "policy"
    seed: int = 0

    @property
    def horizon(self) -> int:
        return len(self.actions)


def _status(rm: Any, q_after: int, final: bool) -> str:
    if rm.is_accepting(q_after):
        return SATISFIED
    if rm.dead is not None and q_after == rm.dead:
        return VIOLATED
    return NOT_SATISFIED if final else PENDING


def check_deviation(
    game: RestorableGame,
    agents: list[AgentID],
    *,
    deviate: AgentID | int | None,
    deviation_step: int = 0,
    deviation_action: int | None = None,
) -> AgentID | None:
    """The deviating agent of a replay (None when none deviates), its arguments checked before
    any replay work: an agent of ``agents`` (id or index), a step >= 0, an action of its space.

    Raises:
        ValueError: naming the argument.
    """
    deviator = None if deviate is None else resolve_agent(str(deviate), agents)
    if isinstance(deviation_step, bool) or not isinstance(deviation_step, (int, np.integer)) or deviation_step < 0:
        raise ValueError(f"deviation_step must be an integer >= 0, got {deviation_step!r}")
    if deviation_action is not None:
        if deviator is None:
            raise ValueError("deviation_action needs deviate (the agent that plays it)")
        n_actions = int(game.action_space(deviator).n)
        if isinstance(deviation_action, bool) or not isinstance(deviation_action, (int, np.integer)) \
                or not 0 <= int(deviation_action) < n_actions:
            raise ValueError(f"deviation_action must be in 0..{n_actions - 1} for {deviator}, got {deviation_action!r}")
    return deviator


def rollout(
    game: RestorableGame,
    specs: Mapping[AgentID, Any],
    policy: JointPolicy,
    *,
    seed: int = 0,
    deviate: AgentID | int | None = None,
    deviation_step: int = 0,
    deviation_action: int | None = None,
    horizon: int | None = None,
) -> Rollout:
    """Replay ``policy`` in ``game`` for H steps.

    Args:
        game: a restorable game (``reset``/``step``/``snapshot``).
        specs: agent → specification (for the satisfaction status and best responses).
        policy: a ``JointPolicy``.
        seed: seeds both the game (``reset(seed=...)``) and the policy's draws.
        deviate: an agent that deviates (id or index), or None.
        deviation_step: the step T from which it deviates.
        deviation_action: the action it plays at every step from T on; None plays its exact
            best response (``exact_best_response``) against the policy, with the first step
            forced off the policy (the best action other than the policy's), so that the
            deviation is visible even when the policy is already a best response.
        horizon: H (default ``game.horizon``).

    Raises:
        ValueError: an unknown agent, a negative step or an invalid action.
    """
    check_seed(seed)
    agents = [str(a) for a in policy.agents]
    horizon = int(game.horizon if horizon is None else horizon)
    deviator = check_deviation(game, agents, deviate=deviate, deviation_step=deviation_step,
                               deviation_action=deviation_action)
    machines = {a: reward_machine(specs[a]) for a in agents}
    br = None
    if deviator is not None and deviation_action is None:
        br = exact_best_response(game, specs[deviator], policy, deviator, horizon=horizon)
    rng = np.random.default_rng(seed)
    game.reset(seed=seed)
    qs = {a: machines[a].initial for a in agents}
    q_before = dict(qs)  # the machines before reading the current state (what the best response reads)
    states, actions, planned, status, punished = [game.snapshot()], [], [], [], [None]
    dev = _Deviation(agents.index(deviator), deviation_step, deviation_action, br) if deviator is not None else None
    deviator_of = policy.deviator if isinstance(policy, ReportsDeviator) else None

    def read(t: int, s: EnvState, memory: Any) -> None:
        q_before.update(qs)
        for a in agents:
            qs[a] = machines[a].transition(qs[a], s)  # the status at s_t: after reading s_0 .. s_t
        status.append({a: _status(machines[a], qs[a], t == horizon) for a in agents})

    def act(t: int, s: EnvState, memory: Any) -> tuple[tuple[int, ...], Any]:
        plan = policy.sample(memory, s, t, rng)
        plan_tuple = tuple(int(plan[a]) for a in agents)
        act = list(plan_tuple) if dev is None else dev.joint(t, s, memory, q_before[deviator], plan_tuple)
        actions.append(tuple(act))
        planned.append(plan_tuple)
        return tuple(act), memory

    def step(s: EnvState, joint: tuple[int, ...]) -> EnvState:
        game.step(dict(zip(agents, joint)))
        states.append(game.snapshot())
        return states[-1]

    def next_memory(memory: Any, s: EnvState, joint: tuple[int, ...], s2: EnvState, t: int) -> Any:
        memory = policy.next_memory(memory, s, joint, s2, t)
        punished.append(deviator_of(memory) if deviator_of is not None else None)
        return memory

    play_episode(states[0], policy.initial_memory(), horizon, act=act, step=step, next_memory=next_memory, read=read)
    mode = "policy" if deviator is None else ("best-response" if deviation_action is None else f"action {deviation_action}")
    return Rollout(
        agents=tuple(agents),
        states=tuple(states),
        actions=tuple(actions),
        planned=tuple(planned),
        status=tuple(status),
        punished=tuple(punished),
        deviator=deviator,
        deviation_step=dev.first if dev is not None else None,
        mode=mode,
        seed=seed,
    )


class _Deviation:
    """What the deviator (agent ``index``) plays from step ``step`` on: ``action`` at every step, or
    (``action`` None) its exact best response ``br``, the first step forced off the policy."""

    def __init__(self, index: int, step: int, action: int | None, br: Any) -> None:
        self.index, self.step, self.action, self.br = index, step, action, br
        self.first: int | None = None  # the first step it played other than the policy

    def joint(self, t: int, s: EnvState, memory: Any, q_dev: int, plan: tuple[int, ...]) -> list[int]:
        """The joint action played at step t: the policy's ``plan`` with the deviator's action replaced
        from ``step`` on (``q_dev``: the deviator's machine state before reading s)."""
        act, i = list(plan), self.index
        if t < self.step:
            return act
        if self.action is not None:
            act[i] = int(self.action)
        elif self.br is not None:
            if self.first is None:
                act[i] = self.br.action(t, s, memory, q_dev, exclude=plan[i])
            else:
                act[i] = self.br.action(t, s, memory, q_dev, prefer=plan[i])
        if act[i] != plan[i] and self.first is None:
            self.first = t
        return act
