"""LearnEdgePolicy and ReachDistribution (§6.4.4) for one product edge.

Cooperative tabular Q-learning over joint actions (all agents as one). The Q-learning
state is (game state, edge-monitor state), so the reward 1(ζ ⊨_B e) is Markov in it.
Episodes start from η_ū (a sample of concrete states), and end when e is achieved (reward
1) or violated (reward 0), or at the episode cap. ε-greedy exploration; unvisited states
get the fixed default action. Every simulator step goes through the counting sampler.

Vectorization (``learn_edge_policy``, ``reach_distribution``). ``envs`` episodes run in
lockstep slots on the sampler's integer-indexed simulator (``Sampler.sample_batch``): one
batch step advances every slot by one simulator step; a slot whose episode ended (achieved,
violated, or at the cap) restarts at once from a fresh start drawn uniformly from η_ū.
Exactly ``config.edge_steps`` steps are taken (the last batch is truncated). Game states
are integer ids, monitor states and feature bitmasks are interned into a tabulated monitor
(``vectorized.IndexedMonitor``: (monitor id, state id) → next monitor id, filled by the
Python monitor the first time a pair is seen), and Q is a numpy array with one row per
visited (state id, monitor id), each row's argmax and max kept up to date after every
update (``vectorized.RowIndex``), so a batch step is a handful of array operations.

Why it learns the same thing in distribution: each slot is an episode of the same process
as the sequential learner's — same start distribution, same transition kernel, same
ε-greedy rule (ties to the lowest joint-action index), same rewards, same cap and the same
update target r + γ max Q(s', m'). Two things differ, the usual vectorized-environment
trade: (1) a slot choosing its action at batch step b sees the updates of all slots up to
step b − 1 but not those of the other slots at step b (its own previous update it does
see), i.e. targets are staler by at most one batch; (2) c updates of the same entry in one
batch are applied as c sequential updates towards their mean target, which is what the c
sequential updates give on average over their order (``vectorized.collision_update``). The
fixed point of the update and the step budget are unchanged; ``envs=1`` is the sequential
algorithm (with a different random stream). ``tests/learning/test_vectorized.py`` checks
that the two learn edge policies with the same success probabilities (the sequential
reference implementations live beside that test).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..graph.product import EdgeMonitor, EdgeStatus
from ..markov.sampler import Sampler
from ..types import EnvState
from ..validation import positive_int
from .config import QLearningConfig
from .policies import EdgePolicy
from .vectorized import IndexedMonitor, PairTable, RowIndex

__all__ = [
    "DEFAULT_ENVS",
    "QLearningConfig",
    "MonitorFeatures",
    "learn_edge_policy",
    "reach_distribution",
]

_RUNNING, _ACHIEVED = EdgeStatus.RUNNING, EdgeStatus.ACHIEVED
RUNNING, ACHIEVED = int(_RUNNING), int(_ACHIEVED)  # plain ints to compare numpy status arrays with


class MonitorFeatures:
    """Monitor feature bits per state, computed once per state."""

    def __init__(self, monitor: EdgeMonitor, cache: dict[EnvState, int] | None = None) -> None:
        self.monitor = monitor
        self.cache: dict[EnvState, int] = cache if cache is not None else {}

    def __call__(self, state: EnvState) -> int:
        bits = self.cache.get(state)
        if bits is None:
            bits = self.monitor.features(state)
            self.cache[state] = bits
        return bits


DEFAULT_ENVS = 256
"""Lockstep episode slots of ``learn_edge_policy`` (at most; see ``_num_envs``)."""

_MIN_BATCH_STEPS = 64
"""Small budgets use fewer slots so that every run has at least this many batch steps: value
propagates back by one step per batch step, and an episode may need up to ``episode_cap``."""


def _num_envs(envs: int | None, budget: int) -> int:
    if envs is None:
        return max(1, min(DEFAULT_ENVS, budget // _MIN_BATCH_STEPS))
    return positive_int("envs", envs)


class _StartDraws:
    """Uniform draws from η_ū that start an episode, with the sequential learner's early exit:
    draws whose monitor status is already decided are skipped (idle episodes), and once more
    than 1000 of them make up more than 10/11 of all draws there is nothing to learn."""

    def __init__(self, start_ids: npt.NDArray[np.int64], running: npt.NDArray[np.bool_], rng: np.random.Generator) -> None:
        self.ids = start_ids
        self.running = running
        self.all_run = bool(running.all())
        self.rng = rng
        self.episodes = 0
        self.idle = 0
        self.stopped = False
        self._buffer = np.zeros(0, dtype=np.int64)

    def draw(self, k: int) -> npt.NDArray[np.int64]:
        """Up to ``k`` start indices (into ``ids``) whose edge is still undecided; fewer once stopped."""
        n = len(self.ids)
        if self.all_run:  # from a buffer of draws (one generator call per 4096 episodes)
            self.episodes += k
            if len(self._buffer) < k:
                self._buffer = np.concatenate([self._buffer, self.rng.integers(0, n, size=max(k, 4096))])
            drawn, self._buffer = self._buffer[:k], self._buffer[k:]
            return drawn
        out: list[npt.NDArray[np.int64]] = []
        need = k
        while need > 0 and not self.stopped:
            chunk = self.rng.integers(0, n, size=max(2 * need, 64))
            live = self.running[chunk]
            idle = self.idle + np.cumsum(~live)
            episodes = self.episodes + np.arange(1, len(chunk) + 1)
            stop = np.flatnonzero(~live & (idle > 1000) & (idle > 10 * episodes // 11))
            live_pos = np.flatnonzero(live)
            end = len(chunk) if len(live_pos) < need else int(live_pos[need - 1]) + 1  # draws used
            if len(stop) and stop[0] < end:
                end = int(stop[0]) + 1
                self.stopped = True
            taken = chunk[:end][live[:end]]
            out.append(taken)
            need -= len(taken)
            self.episodes += end
            self.idle += int((~live[:end]).sum())
        return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def learn_edge_policy(
    sampler: Sampler,
    monitor: EdgeMonitor,
    starts: Sequence[EnvState],
    *,
    config: QLearningConfig,
    default: int,
    rng: np.random.Generator,
    feature_cache: dict[EnvState, int] | None = None,
    envs: int | None = None,
) -> EdgePolicy:
    """Learn π_e by Q-learning from start states drawn uniformly from ``starts`` (η_ū).

    ``envs`` episodes run in lockstep (module docstring); default ``min(256, edge_steps // 64)``
    (at least 1), so that small budgets still get ≥ 64 batch steps. ``envs=1`` plays one
    episode after the other. All randomness comes from ``rng`` (and the game's own
    simulator stream, seeded by the sampler), so the same seed gives the same policy.

    Returns:
        The greedy edge policy (default action where unvisited) with ``steps`` = simulator
        steps used (``config.edge_steps``, fewer only when every start decides the edge).
    """
    budget = config.edge_steps
    num_envs = _num_envs(envs, budget)
    eps, lr, gamma, cap = config.exploration, config.learning_rate, config.discount, config.episode_cap
    mon = IndexedMonitor(monitor, sampler.state_of, MonitorFeatures(monitor, feature_cache))
    num_actions = len(sampler.joint_actions)
    start_ids = np.array([sampler.index(s) for s in starts], dtype=np.int64)
    start_mid = mon.start(start_ids)
    draws = _StartDraws(start_ids, mon.status[start_mid] == RUNNING, rng)
    if not draws.running.any() or budget <= 0:
        return EdgePolicy(table={}, default=default, steps=0)
    q = RowIndex(num_actions)
    start_row = q.rows(start_ids, start_mid)

    # slot state: game state id, monitor id, Q row of (state, monitor state), steps into the episode
    first = draws.draw(num_envs)
    sid, mid, row = start_ids[first], start_mid[first], start_row[first]
    age = np.zeros(len(sid), dtype=np.int64)
    steps = 0
    while steps < budget and len(sid):
        if len(sid) > budget - steps:  # the last batch: only as many steps as the budget has left
            keep = budget - steps
            sid, mid, row, age = sid[:keep], mid[:keep], row[:keep], age[:keep]
        k = len(sid)
        acts = q.best[row]  # greedy: ties → lowest index, as row.index(max(row))
        # ε-greedy from one uniform u per slot: explore iff u < ε, and then u/ε is again
        # uniform on [0, 1), so ⌊(u/ε)·|A|⌋ is a uniform random joint action
        u = rng.random(k)
        explore = np.flatnonzero(u < eps)
        if len(explore):
            acts[explore] = np.minimum((u[explore] * (num_actions / eps)).astype(np.int64), num_actions - 1)
        nxt = sampler.sample_batch(sid, acts)
        steps += k
        mid2 = mon.step(mid, nxt)
        status = mon.status[mid2]
        row2 = q.rows(nxt, mid2)  # (Q of a decided pair stays 0 forever: never a current state)
        running = status == RUNNING
        target = np.where(running, gamma * q.best_value[row2], status == ACHIEVED)
        q.update(row, acts, target, lr)
        age += 1
        done = np.flatnonzero(~running | (age >= cap))
        sid, mid, row = nxt, mid2, row2
        if len(done):
            fresh = draws.draw(len(done))
            if len(fresh) < len(done):  # nothing left to learn: stop as the sequential learner does
                break
            sid[done], mid[done], row[done], age[done] = start_ids[fresh], start_mid[fresh], start_row[fresh], 0
    return EdgePolicy(table=_greedy_table(sampler, mon, q), default=default, steps=steps)


def _greedy_table(sampler: Sampler, mon: IndexedMonitor, q: RowIndex) -> dict[tuple[EnvState, tuple[int, ...]], int]:
    """{(state, monitor state): argmax_a Q} over the rows with max Q > 0."""
    keep = np.flatnonzero(q.best_value[: len(q.state)] > 0.0)
    state_of, states = sampler.state_of, mon.table.states
    keys = [(state_of(q.state[r]), states[q.monitor[r]]) for r in keep.tolist()]
    return dict(zip(keys, q.best[keep].tolist()))


def reach_distribution(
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
    """Run π_e from η_ū ``rollouts`` times: (estimated success probability, reach states).

    All rollouts advance in lockstep on the vectorized simulator; each is the same process as
    a sequential rollout (start drawn uniformly, π_e's action, stop when e is decided or after
    ``cap`` steps). The reach states — the first states at which a trajectory achieves e, a
    sample of η_{v̄,e} that ``restore`` can resume from — are listed in rollout order.
    """
    if rollouts <= 0:
        return 0.0, []
    mon = IndexedMonitor(monitor, sampler.state_of, MonitorFeatures(monitor, feature_cache))
    start_ids = np.array([sampler.index(s) for s in starts], dtype=np.int64)
    sid = start_ids[rng.integers(0, len(start_ids), size=rollouts)]
    mid = mon.start(sid)
    table, default, states, state_of = policy.table, policy.default, mon.table.states, sampler.state_of
    # (state id, monitor id) → π_e's joint-action index
    acts_of = PairTable(lambda s, m: [table.get((state_of(i), states[j]), default) for i, j in zip(s.tolist(), m.tolist())])
    live = np.flatnonzero(mon.status[mid] == RUNNING)
    for _ in range(cap):
        if not len(live):
            break
        s, m = sid[live], mid[live]
        acts = acts_of(s, m)
        nxt = sampler.sample_batch(s, acts)
        m2 = mon.step(m, nxt)
        sid[live], mid[live] = nxt, m2
        live = live[mon.status[m2] == RUNNING]
    achieved = np.flatnonzero(mon.status[mid] == ACHIEVED)
    reached = [sampler.state_of(int(s)) for s in sid[achieved]]
    return len(reached) / rollouts, reached
