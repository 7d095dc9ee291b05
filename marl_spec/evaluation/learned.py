"""Learned evaluation of a joint policy, the thesis' way (§6.7): J_i by Monte Carlo, br_i by
tabular Q-learning against the fixed policy (its memory tracked), every step counted by a
``Sampler``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import GameCapabilityError
from ..learning.qlearning import QLearningConfig
from ..markov.episode import joint_policy_actor, play_episode
from ..markov.sampler import Sampler
from ..rng import as_generator
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..types import AgentID
from ..validation import check_game_and_specs, check_policy, check_specs_on_state, in_range, positive_int
from .result import Evaluation

__all__ = ["learned_scores"]


def learned_scores(
    game: Any,
    specs: Mapping[AgentID, Spec],
    policy: Any,
    *,
    episodes: int = 500,
    br_steps: int = 300_000,
    exploration: float = QLearningConfig.exploration,
    learning_rate: float = QLearningConfig.learning_rate,
    seed: int | np.random.Generator | None = 0,
) -> Evaluation:
    """J_i by Monte Carlo and br_i by single-agent Q-learning against the fixed policy (§6.7, the thesis' way).

    For each agent i, tabular ε-greedy Q-learning over (t, s, policy memory, q_i) — the policy's
    memory reads the joint action actually played, so deviations trigger its punishments —
    for ``br_steps`` simulator steps (undiscounted, finite horizon, reward from ℛ_i); the greedy
    response is then evaluated by ``episodes`` rollouts. The learned best response is a lower
    bound on the true one, so the learned ε_min tends to underestimate the exact one. Every
    simulator step is counted in ``samples``.

    Raises:
        ValueError: ``episodes`` or ``br_steps`` not positive.
        GameCapabilityError: the game cannot be reset and stepped (or has no horizon).
    """
    positive_int("episodes", episodes)
    positive_int("br_steps", br_steps)
    in_range("exploration", exploration, 0.0, 1.0)
    in_range("learning_rate", learning_rate, 0.0, 1.0, low_open=True)
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"evaluation needs the game's horizon H; {type(game).__name__} has no `horizon`")
    check_game_and_specs(game, specs, "learned evaluation")
    check_policy(game, policy, "learned evaluation")
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, require_restore=False, who="learned evaluation")
    agents = sampler.agents
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    machines = [reward_machine(specs[a]) for a in agents]
    s0 = sampler.initial_state

    Response = Callable[[int, Any, Any, int, list[int]], None]
    policy_act, next_memory = joint_policy_actor(policy, rng)

    def rollout(tracked: list[RewardMachine], response: Response | None) -> list[int]:
        """One episode s₀ … s_H of the policy, the RM return of each machine of ``tracked`` (1 iff
        its spec holds); ``response(t, s, memory, q, joint)`` may replace one agent's action
        in ``joint``, q being the first tracked machine's state before reading s."""
        qs = [rm.initial for rm in tracked]
        q_before = [qs[0]]
        total = [0] * len(tracked)

        def read(t: int, s: Any, mem: Any) -> None:
            q_before[0] = qs[0]
            for k, rm in enumerate(tracked):
                qs[k], r = rm.step(qs[k], s)
                total[k] += r

        def act(t: int, s: Any, mem: Any) -> tuple[tuple[int, ...], Any]:
            if response is None:
                return policy_act(t, s, mem)
            joint = list(policy.sample(mem, s, t, rng).values())
            response(t, s, mem, q_before[0], joint)
            return tuple(joint), mem

        play_episode(s0, policy.initial_memory(), horizon, act=act, step=sampler.sample,
                     next_memory=next_memory, read=read)
        return total

    with sampler.phase("evaluation"):
        on_policy = np.array([rollout(machines, None) for _ in range(episodes)], dtype=float)
    scores = {str(a): float(on_policy[:, i].mean()) for i, a in enumerate(agents)}
    brs: dict[str, float] = {}
    for i, agent in enumerate(agents):
        q_table = _learn_best_response(
            sampler, policy, machines[i], i, horizon=horizon, steps=br_steps, exploration=exploration,
            learning_rate=learning_rate, rng=rng,
        )

        def greedy(
            t: int, s: Any, mem: Any, q: int, joint: list[int], i: int = i, q_table: dict[Any, list[float]] = q_table
        ) -> None:
            row = q_table.get((t, s, mem, q))
            if row is not None:
                joint[i] = row.index(max(row))

        with sampler.phase("evaluation"):
            returns = [rollout([machines[i]], greedy)[0] for _ in range(episodes)]
        brs[str(agent)] = float(np.mean(returns))
    return Evaluation.of(
        scores, brs, "learned",
        samples=int(sampler.steps),
        details={"episodes": int(episodes), "br_steps": int(br_steps), "samples_by_phase": dict(sampler.by_phase)},
    )


def _learn_best_response(
    sampler: Sampler,
    policy: Any,
    rm: RewardMachine,
    i: int,
    *,
    horizon: int,
    steps: int,
    exploration: float,
    learning_rate: float,
    rng: np.random.Generator,
) -> dict[Any, list[float]]:
    """br_i's Q-table over (t, s, memory, q_i): ε-greedy Q-learning for agent i against the fixed
    ``policy`` for ``steps`` simulator steps (phase "best-response"), undiscounted, reward from ℛ_i.

    Episodes run on ``play_episode``: reading s_t gives r_t = δ_r(q_t, s_t), and the update of
    Q(t − 1, ·) towards r_{t−1} + max Q(t, s_t, memory, q_t) (or + r_H at t = H) is made there.
    """
    q_table: dict[Any, list[float]] = {}
    zeros = [0.0] * sampler.action_sizes[i]
    done = [0]
    q = [rm.initial]
    last: list[Any] = []  # [row, action, reward] of the step whose update is pending

    def update(t: int, s: Any, mem: Any, r: int) -> None:
        """The pending update of the step into (t, s_t, memory, q_t), r = δ_r(q_t, s_t)."""
        row, ai, r_prev = last
        if t == horizon:
            target = r_prev + r
        else:
            nxt = q_table.get((t, s, mem, q[0]))
            target = r_prev + (max(nxt) if nxt is not None else 0.0)
        row[ai] += learning_rate * (target - row[ai])
        last.clear()

    def read(t: int, s: Any, mem: Any) -> None:
        q_next, r = rm.step(q[0], s)
        if last:
            update(t, s, mem, r)
        if t < horizon:
            key = (t, s, mem, q[0])
            row = q_table.get(key)
            if row is None:
                row = q_table[key] = list(zeros)
            last[:] = [row, None, r]
        q[0] = q_next

    def act(t: int, s: Any, mem: Any) -> tuple[tuple[int, ...], Any]:
        row = last[0]
        ai = int(rng.integers(len(row))) if rng.random() < exploration else row.index(max(row))
        last[1] = ai
        joint = list(policy.sample(mem, s, t, rng).values())
        joint[i] = ai
        return tuple(joint), mem

    def step(s: Any, a: tuple[int, ...]) -> Any:
        done[0] += 1
        return sampler.sample(s, a)

    with sampler.phase("best-response"):
        while done[0] < steps:
            q[0] = rm.initial
            last.clear()
            t, s, mem = play_episode(sampler.initial_state, policy.initial_memory(), horizon, act=act, step=step,
                                     next_memory=policy.next_memory, read=read, stop=lambda: done[0] >= steps)
            if last:  # the budget ended the episode: the last step's update is still due
                update(t, s, mem, rm.reward(q[0], s))
    return q_table
