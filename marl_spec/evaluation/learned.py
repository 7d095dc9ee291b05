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
from ..markov.protocols import RestorableGame
from ..markov.sampler import Sampler
from ..policy import JointPolicy
from ..rng import as_generator, child_seed
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..types import AgentID
from ..validation import check_game_and_specs, check_policy, check_specs_on_state, in_range, positive_int
from .result import Evaluation

__all__ = ["BestResponseTable", "learned_scores"]

CAUTION = 1.0
"""z of the π-anchored greedy play (``BestResponseTable``): a tried action replaces π's own only if
its value less z/√visits beats π's action's value plus z/√visits (values are probabilities)."""


def learned_scores(
    game: RestorableGame,
    specs: Mapping[AgentID, Spec],
    policy: JointPolicy,
    *,
    episodes: int = 500,
    br_steps: int = 300_000,
    exploration: float = QLearningConfig.exploration,
    learning_rate: float = QLearningConfig.learning_rate,
    seed: int | np.random.Generator | None = 0,
) -> Evaluation:
    """J_i by Monte Carlo and br_i by single-agent Q-learning against the fixed policy (§6.7, the thesis' way).

    For each agent i, tabular Q-learning (``learn_best_response``) over (t, s, policy memory, q_i,
    whether i has left π yet) — the policy's memory reads the joint action actually played, so
    deviations trigger its punishments — for ``br_steps`` simulator steps (undiscounted, finite
    horizon, reward from ℛ_i); the greedy response is then evaluated by ``episodes`` rollouts.
    Rollout k of each response draws the same random numbers as rollout k of π (common random
    numbers: the game is reset with episode k's seed), so the two coincide until the response
    leaves π and the gain J_i(π₋ᵢ, br_i) − J_i(π) carries far less noise than either value.
    The learned best response is a real response, so its value is (up to Monte-Carlo noise) a
    lower bound on the true one, and the learned ε_min tends to underestimate the exact one
    (by about the gains too small to tell from sampling error within ``br_steps``). Every
    simulator step is counted in ``samples``.

    Raises:
        ValueError: ``episodes`` or ``br_steps`` not positive.
        GameCapabilityError: the game cannot be reset and stepped (or has no horizon).
    """
    _check_arguments(game, specs, policy, episodes, br_steps, exploration, learning_rate)
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, require_restore=False, who="learned evaluation")
    agents = sampler.agents
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    machines = [reward_machine(specs[a]) for a in agents]
    episode_seeds = [(child_seed(rng), child_seed(rng)) for _ in range(episodes)]  # (the game's, the policy's)
    rollout = _Rollouts(game, policy, sampler, horizon, episode_seeds)
    with sampler.phase("evaluation"):
        on_policy = np.array([rollout(k, machines, None) for k in range(episodes)], dtype=float)
    scores = {str(a): float(on_policy[:, i].mean()) for i, a in enumerate(agents)}
    brs: dict[str, float] = {}
    for i, agent in enumerate(agents):
        table = learn_best_response(
            sampler, policy, machines[i], i, horizon=horizon, steps=br_steps, exploration=exploration,
            learning_rate=learning_rate, rng=rng,
        )
        with sampler.phase("evaluation"):
            returns = [rollout(k, [machines[i]], _GreedyResponse(table, i))[0] for k in range(episodes)]
        brs[str(agent)] = float(np.mean(returns))
    return Evaluation.of(
        scores, brs, "learned",
        samples=int(sampler.steps),
        details={"episodes": int(episodes), "br_steps": int(br_steps), "samples_by_phase": dict(sampler.by_phase)},
    )


def _check_arguments(
    game: Any, specs: Mapping[AgentID, Spec], policy: JointPolicy, episodes: Any, br_steps: Any, exploration: Any,
    learning_rate: Any,
) -> None:
    """``learned_scores``' refusals, before any step (see its Raises)."""
    positive_int("episodes", episodes)
    positive_int("br_steps", br_steps)
    in_range("exploration", exploration, 0.0, 1.0)
    in_range("learning_rate", learning_rate, 0.0, 1.0, low_open=True)
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"evaluation needs the game's horizon H; {type(game).__name__} has no `horizon`")
    check_game_and_specs(game, specs, "learned evaluation")
    check_policy(game, policy, "learned evaluation")


_Response = Callable[[int, Any, Any, int, list[int]], None]
"""``response(t, s, memory, q, joint)``: replaces one agent's action in ``joint``."""


class _Rollouts:
    """Episodes of the policy on the game, episode k from its own seeds (the game's and the policy's)."""

    def __init__(
        self, game: Any, policy: JointPolicy, sampler: Sampler, horizon: int, episode_seeds: list[tuple[int, int]]
    ) -> None:
        self.game, self.policy, self.sampler, self.horizon = game, policy, sampler, horizon
        self.episode_seeds = episode_seeds

    def __call__(self, k: int, tracked: list[RewardMachine], response: _Response | None) -> list[int]:
        """Episode k (s₀ … s_H) of the policy, the RM return of each machine of ``tracked`` (1 iff
        its spec holds); ``response(t, s, memory, q, joint)`` may replace one agent's action
        in ``joint``, q being the first tracked machine's state before reading s.

        Episode k draws from its own seeds (the game's and the policy's), whoever responds: the
        rollouts of π and of a response coincide until the response leaves π (common random
        numbers), so J_i(π₋ᵢ, br_i) − J_i(π) is estimated with far less noise than either."""
        policy = self.policy
        game_seed, policy_seed = self.episode_seeds[k]
        self.game.reset(seed=game_seed)
        draws = as_generator(policy_seed)
        policy_act, next_memory = joint_policy_actor(policy, draws)
        qs = [rm.initial for rm in tracked]
        q_before = [qs[0]]
        total = [0] * len(tracked)

        def read(t: int, s: Any, mem: Any) -> None:
            q_before[0] = qs[0]
            for j, rm in enumerate(tracked):
                qs[j], r = rm.step(qs[j], s)
                total[j] += r

        def act(t: int, s: Any, mem: Any) -> tuple[tuple[int, ...], Any]:
            if response is None:
                return policy_act(t, s, mem)
            joint = list(policy.sample(mem, s, t, draws).values())
            response(t, s, mem, q_before[0], joint)
            return tuple(joint), mem

        play_episode(self.sampler.initial_state, policy.initial_memory(), self.horizon, act=act,
                     step=self.sampler.sample, next_memory=next_memory, read=read)
        return total


class _GreedyResponse:
    """Agent i's greedy play from a ``BestResponseTable`` in rollouts: replaces π's action in ``joint``."""

    def __init__(self, table: BestResponseTable, i: int) -> None:
        self.table, self.i = table, i
        self.left = False  # whether the response has left π in the current rollout

    def __call__(self, t: int, s: Any, mem: Any, q: int, joint: list[int]) -> None:
        if t == 0:
            self.left = False
        a = self.table.greedy((t, s, mem, q, self.left), joint[self.i])
        self.left = self.left or a != joint[self.i]
        joint[self.i] = a


class BestResponseTable:
    """Q-values of agent i's response per row (t, s, memory, q_i, left), ``left`` telling whether i
    has already played other than π in the episode, with the visit count of each (row, action).

    Greedy play (``greedy``) is anchored on π: before leaving π, agent i keeps π's own action
    unless another tried action's value, less CAUTION / √visits, beats π's action's value plus
    CAUTION / √visits (and never where π's action is untried); having left π — being punished —
    it plays an action of highest value (ties to π's action). A sampling error alone therefore
    rarely makes it leave a good π, which on long horizons would be punished for the rest of the
    episode.
    """

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions
        self.values: dict[Any, list[float]] = {}
        self.visits: dict[Any, list[int]] = {}

    def row(self, key: Any) -> tuple[list[float], list[int]]:
        values = self.values.get(key)
        if values is None:
            values, visits = self.values[key], self.visits[key] = [0.0] * self.n_actions, [0] * self.n_actions
            return values, visits
        return values, self.visits[key]

    def greedy(self, key: Any, default: int) -> int:
        """The greedy action at row ``key`` (``default``, π's own action, at an unvisited row)."""
        values = self.values.get(key)
        if values is None:
            return default
        return _greedy(values, self.visits[key], default, 0.0 if key[-1] else CAUTION)


def _greedy(values: list[float], visits: list[int], default: int, caution: float) -> int:
    """π's own action ``default`` unless another action is better (see ``BestResponseTable``)."""
    if not caution:
        best = max(values)
        return default if values[default] >= best else values.index(best)
    n = visits[default]
    if not n:
        return default
    best, choice = values[default] + caution / n**0.5, default
    for a, (value, m) in enumerate(zip(values, visits)):
        if m and a != default and value - caution / m**0.5 > best:
            best, choice = value - caution / m**0.5, a
    return choice


def learn_best_response(
    sampler: Sampler,
    policy: JointPolicy,
    rm: RewardMachine,
    i: int,
    *,
    horizon: int,
    steps: int,
    exploration: float,
    learning_rate: float,
    rng: np.random.Generator,
) -> BestResponseTable:
    """br_i by Q-learning for agent i against the fixed ``policy`` for ``steps`` simulator steps
    (phase "best-response"), undiscounted, reward from ℛ_i.

    Q(t, x, a) estimates r(q_t, s_t) + E[V(t + 1, x')], V(x) the value of the greedy action at x
    (r_H at t + 1 = H), so V(0, x₀) estimates J_i(π₋ᵢ, br_i). Three choices make it converge
    within the harness' budgets on long horizons — without them, greedy play at a row of equal
    values took action 0, left π at once and was punished, and the on-path states where leaving
    pays were hardly ever reached:

    - the behaviour is the π-anchored greedy play of ``BestResponseTable``, with a uniformly
      random action instead with probability ``exploration`` per step;
    - each episode's updates are made from its last step back to its first, so a reward at the
      end reaches s₀ in the same episode;
    - the step size of a (row, action) is max(``learning_rate``, 1 / visits): a sample average
      until it reaches the published rate (no bias towards the initial 0).

    Episodes run on ``play_episode``; reading s_t gives r_t = δ_r(q_t, s_t).
    """
    table = BestResponseTable(sampler.action_sizes[i])
    done = [0]
    q = [rm.initial]
    left = [False]
    last_reward = [0]
    trail: list[list[Any]] = []  # [row key, action, r_t, π's action] of each step taken

    def read(t: int, s: Any, mem: Any) -> None:
        q_before = q[0]
        q[0], r = rm.step(q_before, s)
        last_reward[0] = r
        if t < horizon:
            trail.append([(t, s, mem, q_before, left[0]), -1, r, -1])

    def act(t: int, s: Any, mem: Any) -> tuple[tuple[int, ...], Any]:
        entry = trail[-1]
        joint = list(policy.sample(mem, s, t, rng).values())
        ai = int(rng.integers(table.n_actions)) if rng.random() < exploration else table.greedy(entry[0], joint[i])
        entry[1], entry[3] = ai, joint[i]
        left[0] = left[0] or ai != joint[i]
        joint[i] = ai
        return tuple(joint), mem

    def step(s: Any, a: tuple[int, ...]) -> Any:
        done[0] += 1
        return sampler.sample(s, a)

    def learn(v_next: float) -> None:
        """The updates of the episode's steps, last first, from V of the state after the last step."""
        for key, ai, r, default in reversed(trail):
            values, visits = table.row(key)
            visits[ai] += 1
            values[ai] += max(learning_rate, 1.0 / visits[ai]) * (r + v_next - values[ai])
            v_next = values[table.greedy(key, default)]

    with sampler.phase("best-response"):
        while done[0] < steps:
            q[0], left[0] = rm.initial, False
            trail.clear()
            t, s, mem = play_episode(sampler.initial_state, policy.initial_memory(), horizon, act=act, step=step,
                                     next_memory=policy.next_memory, read=read, stop=lambda: done[0] >= steps)
            if t == horizon:
                learn(float(last_reward[0]))  # V_H = r_H
            else:  # the budget ended the episode at s_t (not read): bootstrap from its row
                key = (t, s, mem, q[0], left[0])
                values = table.values.get(key)
                learn(max(values) if values is not None else 0.0)
    return table
