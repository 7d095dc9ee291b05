"""The sequential reference implementations of LearnEdgePolicy and ReachDistribution (§6.4.4):
one episode after the other, what the vectorized learners of ``marl_spec.learning.qlearning``
are checked against."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from marl_spec.graph.product import EdgeMonitor, EdgeStatus
from marl_spec.learning.policies import EdgePolicy
from marl_spec.learning.qlearning import MonitorFeatures, QLearningConfig
from marl_spec.markov.sampler import Sampler
from marl_spec.types import EnvState

_RUNNING, _ACHIEVED = EdgeStatus.RUNNING, EdgeStatus.ACHIEVED


def learn_edge_policy_sequential(
    sampler: Sampler,
    monitor: EdgeMonitor,
    starts: Sequence[EnvState],
    *,
    config: QLearningConfig,
    default: int,
    rng: np.random.Generator,
    feature_cache: dict[EnvState, int] | None = None,
) -> EdgePolicy:
    """Learn π_e by Q-learning from start states drawn uniformly from ``starts`` (η_ū), one
    episode after the other (the reference implementation of ``learn_edge_policy``).

    Returns:
        The greedy edge policy (default action where unvisited) with ``steps`` = simulator
        steps used (≤ ``config.edge_steps``).
    """
    feat = MonitorFeatures(monitor, feature_cache)
    num_actions = len(sampler.joint_actions)
    joint_actions = sampler.joint_actions
    q: dict[tuple[EnvState, tuple[int, ...]], list[float]] = {}
    budget = config.edge_steps
    eps, lr, gamma, cap = config.exploration, config.learning_rate, config.discount, config.episode_cap
    start_bits = monitor.start_bits
    step_bits = monitor.step_bits
    status = monitor.status
    sample = sampler.sample
    # pre-drawn randomness (one stream, same result for the same seed)
    explore = rng.random(budget) < eps
    random_actions = rng.integers(0, num_actions, size=budget)
    starts = list(starts)
    start_draws = rng.integers(0, len(starts), size=budget + 1)
    steps = 0
    episode = 0
    idle = 0
    zeros = [0.0] * num_actions
    while steps < budget:
        s = starts[start_draws[episode % len(start_draws)]]
        episode += 1
        m = start_bits(feat(s))
        if status(m) is not _RUNNING:
            idle += 1
            if idle > 1000 and idle > 10 * episode // 11:
                break  # every start already decides the edge: nothing to learn
            continue
        for _ in range(cap):
            key = (s, m)
            row = q.get(key)
            if row is None:
                row = q[key] = list(zeros)
            if explore[steps]:
                a = int(random_actions[steps])
            else:
                best = max(row)
                a = row.index(best)
            s2 = sample(s, joint_actions[a])
            steps += 1
            m2 = step_bits(m, feat(s2))
            st = status(m2)
            if st is _RUNNING:
                nxt = q.get((s2, m2))
                target = gamma * max(nxt) if nxt is not None else 0.0
            else:
                target = 1.0 if st is _ACHIEVED else 0.0
            row[a] += lr * (target - row[a])
            if st is not _RUNNING or steps >= budget:
                break
            s, m = s2, m2
    table = {key: row.index(max(row)) for key, row in q.items() if max(row) > 0.0}
    return EdgePolicy(table=table, default=default, steps=steps)


def reach_distribution_sequential(
    sampler: Sampler,
    monitor: EdgeMonitor,
    policy: EdgePolicy,
    starts: Sequence[EnvState],
    *,
    rollouts: int,
    cap: int,
    rng: np.random.Generator,
    feature_cache: dict[EnvState, int] | None = None,
) -> tuple[float, list[EnvState]]:
    """Run π_e from η_ū ``rollouts`` times, one after the other (reference for ``reach_distribution``).

    The reach states are the first states at which the trajectory achieves e (a sample of
    η_{v̄,e}, concrete states ``restore`` can resume from).
    """
    feat = MonitorFeatures(monitor, feature_cache)
    starts = list(starts)
    draws = rng.integers(0, len(starts), size=rollouts)
    reached: list[EnvState] = []
    joint_actions = sampler.joint_actions
    for k in range(rollouts):
        s = starts[draws[k]]
        m = monitor.start_bits(feat(s))
        st = monitor.status(m)
        steps = 0
        while st is _RUNNING and steps < cap:
            s = sampler.sample(s, joint_actions[policy.action(s, m)])
            steps += 1
            m = monitor.step_bits(m, feat(s))
            st = monitor.status(m)
        if st is _ACHIEVED:
            reached.append(s)
    return (len(reached) / rollouts if rollouts else 0.0), reached
