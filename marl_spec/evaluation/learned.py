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
    agents, sizes = sampler.agents, sampler.action_sizes
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    machines = [reward_machine(specs[a]) for a in agents]
    s0 = sampler.initial_state

    Response = Callable[[int, Any, Any, int, list[int]], None]

    def rollout(tracked: list[RewardMachine], response: Response | None) -> list[int]:
        """One episode s₀ … s_H of the policy, the RM return of each machine of ``tracked`` (1 iff
        its spec holds); ``response(t, s, memory, q, joint)`` may replace one agent's action
        in ``joint``, q being the first tracked machine's state before reading s."""
        s, mem = s0, policy.initial_memory()
        qs = [rm.initial for rm in tracked]
        total = [0] * len(tracked)
        for t in range(horizon + 1):
            q_before = qs[0]
            for k, rm in enumerate(tracked):
                qs[k], r = rm.step(qs[k], s)
                total[k] += r
            if t == horizon:
                break
            joint = list(policy.sample(mem, s, t, rng).values())
            if response is not None:
                response(t, s, mem, q_before, joint)
            a = tuple(joint)
            s2 = sampler.sample(s, a)
            mem = policy.next_memory(mem, s, a, s2, t)
            s = s2
        return total

    with sampler.phase("evaluation"):
        on_policy = np.array([rollout(machines, None) for _ in range(episodes)], dtype=float)
    scores = {str(a): float(on_policy[:, i].mean()) for i, a in enumerate(agents)}
    brs: dict[str, float] = {}
    for i, agent in enumerate(agents):
        rm = machines[i]
        q_table: dict[Any, list[float]] = {}
        zeros = [0.0] * sizes[i]
        with sampler.phase("best-response"):
            steps = 0
            while steps < br_steps:
                s, mem, q = s0, policy.initial_memory(), rm.initial
                for t in range(horizon):
                    q_next, r = rm.step(q, s)
                    key = (t, s, mem, q)
                    row = q_table.get(key)
                    if row is None:
                        row = q_table[key] = list(zeros)
                    ai = int(rng.integers(sizes[i])) if rng.random() < exploration else row.index(max(row))
                    joint = list(policy.sample(mem, s, t, rng).values())
                    joint[i] = ai
                    a = tuple(joint)
                    s2 = sampler.sample(s, a)
                    steps += 1
                    mem2 = policy.next_memory(mem, s, a, s2, t)
                    if t == horizon - 1:
                        target = r + rm.reward(q_next, s2)
                    else:
                        nxt = q_table.get((t + 1, s2, mem2, q_next))
                        target = r + (max(nxt) if nxt is not None else 0.0)
                    row[ai] += learning_rate * (target - row[ai])
                    s, mem, q = s2, mem2, q_next
                    if steps >= br_steps:
                        break

        def greedy(
            t: int, s: Any, mem: Any, q: int, joint: list[int], i: int = i, q_table: dict[Any, list[float]] = q_table
        ) -> None:
            row = q_table.get((t, s, mem, q))
            if row is not None:
                joint[i] = row.index(max(row))

        with sampler.phase("evaluation"):
            returns = [rollout([rm], greedy)[0] for _ in range(episodes)]
        brs[str(agent)] = float(np.mean(returns))
    return Evaluation.of(
        scores, brs, "learned",
        samples=int(sampler.steps),
        details={"episodes": int(episodes), "br_steps": int(br_steps), "samples_by_phase": dict(sampler.by_phase)},
    )
