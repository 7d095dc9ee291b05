"""LearnEdgePolicy and ReachDistribution (§6.4.4) for product edges.

Cooperative tabular Q-learning over joint actions (all agents as one). The Q-learning
state is (game state, edge-monitor state), so the reward 1(ζ ⊨_B e) is Markov in it.
Episodes start from η_ū (a sample of concrete states), and end when e is achieved (reward
1) or violated (reward 0), or at the episode cap. ε-greedy exploration; unvisited states
get the fixed default action. Every simulator step goes through the counting sampler.

Vectorization (``learn_edge_policy``, ``reach_distribution``). ``envs`` episodes run in
lockstep slots on the sampler's integer-indexed simulator (``Sampler.sample_batch``): one
batch step advances every slot by one simulator step; a slot whose episode ended (achieved,
violated, or at the cap) restarts at once from a fresh start drawn uniformly from η_ū.
Exactly ``config.edge_steps`` steps are taken (the last batch is truncated). Several edges
can learn in one batch (``learn_edge_policies``: each its own slots, Q-table and budget, their
monitors on one id space, ``vectorized.MonitorBank``), which changes only the order of the
random draws. Game states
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
from ..tables import PairTable
from ..types import EnvState
from ..validation import positive_int
from .config import QLearningConfig
from .policies import EdgePolicy
from .vectorized import IndexedMonitor, MonitorBank, RowIndex

__all__ = [
    "DEFAULT_ENVS",
    "QLearningConfig",
    "MonitorFeatures",
    "EdgeTask",
    "learn_edge_policy",
    "learn_edge_policies",
    "reach_distribution",
    "reach_distributions",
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
    than 1000 of them make up more than 10/11 of all draws there is nothing to learn.

    The draws come from a buffer (one generator call per 4096 draws or more) and are used in
    order, so the idle and episode counts at every buffered draw, hence where the early exit
    happens, are known when the buffer is filled."""

    def __init__(self, start_ids: npt.NDArray[np.int64], running: npt.NDArray[np.bool_], rng: np.random.Generator) -> None:
        self.ids = start_ids
        self.running = running
        self.all_run = bool(running.all())
        self.rng = rng
        self.episodes = 0
        self.idle = 0
        self.stopped = False
        self._buffer = np.zeros(0, dtype=np.int64)
        self._lives = np.zeros(0, dtype=np.int64)  # live draws in the buffer up to each position (inclusive)
        self._stop = 0  # the buffer position of the early exit (len(buffer) if none)

    def _fill(self, k: int) -> None:
        """At least ``k`` more draws in the buffer (the unused ones first)."""
        self._buffer = np.concatenate([self._buffer, self.rng.integers(0, len(self.ids), size=max(k, 4096))])
        if not self.all_run:
            live = self.running[self._buffer]
            idle = self.idle + np.cumsum(~live)
            episodes = self.episodes + np.arange(1, len(live) + 1)
            stop = np.flatnonzero(~live & (idle > 1000) & (idle > 10 * episodes // 11))
            self._stop = int(stop[0]) if len(stop) else len(live)
            self._lives = np.cumsum(live)

    def draw(self, k: int) -> npt.NDArray[np.int64]:
        """Up to ``k`` start indices (into ``ids``) whose edge is still undecided; fewer once stopped."""
        if self.all_run:
            self.episodes += k
            if len(self._buffer) < k:
                self._fill(k)
            drawn, self._buffer = self._buffer[:k], self._buffer[k:]
            return drawn
        if self.stopped or k <= 0:
            return np.zeros(0, dtype=np.int64)
        while self._stop == len(self._buffer) and (not len(self._lives) or self._lives[-1] < k):
            self._fill(2 * k)  # (not enough undecided draws buffered, and no early exit among them)
        end = int(np.searchsorted(self._lives, k)) + 1 if len(self._lives) and self._lives[-1] >= k else len(self._buffer)
        if self._stop < end:
            end = self._stop + 1
            self.stopped = True
        drawn = self._buffer[:end]
        taken = drawn[self.running[drawn]]
        self.episodes += end
        self.idle += end - len(taken)
        self._buffer, self._lives, self._stop = self._buffer[end:], self._lives[end:] - len(taken), self._stop - end
        return taken


@dataclass(frozen=True)
class EdgeTask:
    """One edge to learn (LearnEdgePolicy) or to roll out (ReachDistribution).

    Attributes:
        monitor: the edge's monitor.
        starts: η_ū, the states episodes start from (drawn uniformly).
        feature_cache: the ``{state: bits}`` cache of the monitor's features (shared with the
            path policies that run the edge).
        policy: π_e, for ReachDistribution.
    """

    monitor: EdgeMonitor
    starts: Sequence[EnvState]
    feature_cache: dict[EnvState, int] | None = None
    policy: EdgePolicy | None = None


def _bank(sampler: Sampler, tasks: Sequence[EdgeTask]) -> MonitorBank:
    return MonitorBank([IndexedMonitor(t.monitor, sampler.state_of, MonitorFeatures(t.monitor, t.feature_cache)) for t in tasks])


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
    task = EdgeTask(monitor, starts, feature_cache)
    return learn_edge_policies(sampler, [task], config=config, default=default, rng=rng, envs=envs)[0]


def learn_edge_policies(
    sampler: Sampler,
    tasks: Sequence[EdgeTask],
    *,
    config: QLearningConfig,
    default: int,
    rng: np.random.Generator,
    envs: int | None = None,
) -> list[EdgePolicy]:
    """``learn_edge_policy`` for several edges at once, each with its own Q-table and budget.

    The edges' slots step together (one ``Sampler.sample_batch`` per batch step for all of them:
    edge after edge, each edge's ``envs`` slots in order), so each edge learns as it would alone;
    only the order of the random draws differs. With one task it is ``learn_edge_policy``, draw
    for draw.
    """
    budget = config.edge_steps
    lr, gamma, cap = config.learning_rate, config.discount, config.episode_cap
    num_actions = len(sampler.joint_actions)
    bank = _bank(sampler, tasks)
    q = RowIndex(num_actions)
    starts = _Starts.of(sampler, tasks, bank, q, rng, budget, _num_envs(envs, budget))
    slots = starts.first_slots(len(tasks))
    steps = np.zeros(len(tasks), dtype=np.int64)
    while len(slots.sid):
        left = budget - steps
        if (left < slots.width).any():  # an edge's last batch: only as many steps as its budget has left
            slots = slots.kept(slots.rank < left[slots.owner])
        acts = _epsilon_greedy(q, slots.row, rng, config.exploration, num_actions)
        nxt = sampler.sample_batch(slots.sid, acts)
        steps += slots.width
        gid2 = bank.step(slots.gid, nxt)
        status = bank.status[gid2]
        row2 = q.rows(nxt, gid2)  # (Q of a decided pair stays 0 forever: never a current state)
        running = status == RUNNING
        target = np.where(running, gamma * q.best_value[row2], status == ACHIEVED)
        q.update(slots.row, acts, target, lr)
        slots.age += 1
        done = np.flatnonzero(~running | (slots.age >= cap))
        slots.sid, slots.gid, slots.row = nxt, gid2, row2
        ended = steps >= budget  # (an edge's episodes restart even then, as the sequential learner's do)
        if len(done):
            starts.restart(slots, done, ended)
        if ended[slots.owner].any():
            slots = slots.kept(~ended[slots.owner])
    tables = _greedy_tables(sampler, bank, q, len(tasks))
    return [EdgePolicy(table=tables[e], default=default, steps=int(steps[e])) for e in range(len(tasks))]


def _epsilon_greedy(
    q: RowIndex, row: npt.NDArray[np.int64], rng: np.random.Generator, eps: float, num_actions: int
) -> npt.NDArray[np.int64]:
    """Each slot's joint action: greedy in its Q row (ties → lowest index, as row.index(max(row))), or
    from one uniform u per slot: explore iff u < ε, and then u/ε is again uniform on [0, 1), so
    ⌊(u/ε)·|A|⌋ is a uniform random joint action."""
    acts = q.best[row]
    u = rng.random(len(row))
    explore = np.flatnonzero(u < eps)
    if len(explore):
        acts[explore] = np.minimum((u[explore] * (num_actions / eps)).astype(np.int64), num_actions - 1)
    return acts


@dataclass
class _Slots:
    """The learning slots of every edge, edge after edge: game state id, monitor (global) id, Q row of
    (state, monitor state), steps into the episode, the edge and the slot's index within its edge."""

    sid: npt.NDArray[np.int64]
    gid: npt.NDArray[np.int64]
    row: npt.NDArray[np.int64]
    age: npt.NDArray[np.int64]
    owner: npt.NDArray[np.int64]
    rank: npt.NDArray[np.int64]
    num_edges: int

    @property
    def width(self) -> npt.NDArray[np.int64]:
        """The slots of each edge."""
        return np.bincount(self.owner, minlength=self.num_edges)

    def kept(self, keep: npt.NDArray[np.bool_]) -> _Slots:
        """The slots of ``keep``."""
        return _Slots(self.sid[keep], self.gid[keep], self.row[keep], self.age[keep], self.owner[keep], self.rank[keep],
                      self.num_edges)


@dataclass
class _Starts:
    """Every learning edge's start states (concatenated: game state id, monitor id, Q row), the start
    draws of each (by task index), where its starts begin, and the first episodes' picks."""

    draws: dict[int, _StartDraws]
    start_at: dict[int, int]
    sid: npt.NDArray[np.int64]
    gid: npt.NDArray[np.int64]
    row: npt.NDArray[np.int64]
    first: list[tuple[int, npt.NDArray[np.int64]]]  # (edge, start indices) of the first episodes

    @classmethod
    def of(
        cls, sampler: Sampler, tasks: Sequence[EdgeTask], bank: MonitorBank, q: RowIndex, rng: np.random.Generator,
        budget: int, num_envs: int,
    ) -> _Starts:
        draws: dict[int, _StartDraws] = {}
        start_at: dict[int, int] = {}
        sids, gids, rows, first = [], [], [], []
        offset = 0
        for edge, task in enumerate(tasks):
            ids = np.array([sampler.index(s) for s in task.starts], dtype=np.int64)
            gid = bank.start(np.full(len(ids), edge, dtype=np.int64), ids)
            d = _StartDraws(ids, bank.status[gid] == RUNNING, rng)
            if not d.running.any() or budget <= 0:
                continue
            draws[edge] = d
            sids.append(ids), gids.append(gid), rows.append(q.rows(ids, gid))
            start_at[edge] = offset
            offset += len(ids)
            first.append((edge, d.draw(num_envs) + start_at[edge]))
        sid, gid, row = (np.concatenate(x) if x else np.zeros(0, dtype=np.int64) for x in (sids, gids, rows))
        return cls(draws, start_at, sid, gid, row, first)

    def first_slots(self, num_edges: int) -> _Slots:
        """The slots of the first episodes (none when no edge learns)."""
        if not self.first:
            empty = np.zeros(0, dtype=np.int64)
            return _Slots(empty, empty, empty, empty, empty, empty, num_edges)
        picks = np.concatenate([p for _, p in self.first])
        owner = np.concatenate([np.full(len(p), e, dtype=np.int64) for e, p in self.first])
        rank = np.concatenate([np.arange(len(p)) for _, p in self.first])  # slot index within its edge
        sid, gid, row = self.sid[picks], self.gid[picks], self.row[picks]
        return _Slots(sid, gid, row, np.zeros(len(sid), dtype=np.int64), owner, rank, num_edges)

    def restart(self, slots: _Slots, done: npt.NDArray[np.int64], ended: npt.NDArray[np.bool_]) -> None:
        """Start new episodes in the slots ``done`` (ascending), in place; an edge whose draws have
        nothing left to learn is marked in ``ended`` (it stops as the sequential learner does)."""
        done_owner = slots.owner[done]  # (ascending: slots are edge after edge)
        cuts = np.flatnonzero(done_owner[1:] != done_owner[:-1]) + 1
        fresh = []
        for lo, hi in zip([0, *cuts.tolist()], [*cuts.tolist(), len(done)]):
            edge = int(done_owner[lo])
            got = self.draws[edge].draw(hi - lo)
            if len(got) < hi - lo:
                ended[edge] = True
                continue
            fresh.append((done[lo:hi], got + self.start_at[edge]))
        if fresh:
            at = np.concatenate([n for n, _ in fresh])
            picks = np.concatenate([g for _, g in fresh])
            slots.sid[at], slots.gid[at], slots.row[at], slots.age[at] = (
                self.sid[picks], self.gid[picks], self.row[picks], 0
            )


def _greedy_tables(sampler: Sampler, bank: MonitorBank, q: RowIndex, n: int) -> list[dict[tuple[EnvState, tuple[int, ...]], int]]:
    """Per edge, {(state, monitor state): argmax_a Q} over its rows with max Q > 0."""
    keep = np.flatnonzero(q.best_value[: len(q.state)] > 0.0)
    gids = np.asarray(q.monitor, dtype=np.int64)[keep]
    owner, local = bank.owner[gids], bank.local[gids]
    tables: list[dict[tuple[EnvState, tuple[int, ...]], int]] = [{} for _ in range(n)]
    state_of = sampler.state_of
    for r, e, m, a in zip(keep.tolist(), owner.tolist(), local.tolist(), q.best[keep].tolist()):
        tables[e][(state_of(q.state[r]), bank.monitors[e].table.states[m])] = a
    return tables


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
    task = EdgeTask(monitor, starts, feature_cache, policy)
    return reach_distributions(sampler, [task], rollouts=rollouts, cap=cap, rng=rng)[0]


def reach_distributions(
    sampler: Sampler, tasks: Sequence[EdgeTask], *, rollouts: int, cap: int, rng: np.random.Generator
) -> list[tuple[float, list[EnvState]]]:
    """``reach_distribution`` for several edges (``EdgeTask`` with its ``policy``) at once: their
    rollouts step together, edge after edge in every batch; with one task it is
    ``reach_distribution``, draw for draw."""
    if rollouts <= 0:
        return [(0.0, []) for _ in tasks]
    bank = _bank(sampler, tasks)
    picks = []
    for task in tasks:
        start_ids = np.array([sampler.index(s) for s in task.starts], dtype=np.int64)
        picks.append(start_ids[rng.integers(0, len(start_ids), size=rollouts)])
    sid = np.concatenate(picks)
    gid = bank.start(np.repeat(np.arange(len(tasks), dtype=np.int64), rollouts), sid)
    state_of = sampler.state_of

    def acts(gids: npt.NDArray[np.int64], sids: npt.NDArray[np.int64]) -> list[int]:
        out = []
        for g, s in zip(gids.tolist(), sids.tolist()):
            e = int(bank.owner[g])
            pol = tasks[e].policy
            assert pol is not None, "reach_distributions needs every task's policy"
            out.append(pol.table.get((state_of(s), bank.monitors[e].table.states[int(bank.local[g])]), pol.default))
        return out

    acts_of = PairTable(acts)  # (monitor id, state id) → π_e's joint-action index
    live = np.flatnonzero(bank.status[gid] == RUNNING)
    for _ in range(cap):
        if not len(live):
            break
        s, g = sid[live], gid[live]
        nxt = sampler.sample_batch(s, acts_of(g, s))
        g2 = bank.step(g, nxt)
        sid[live], gid[live] = nxt, g2
        live = live[bank.status[g2] == RUNNING]
    achieved = (bank.status[gid] == ACHIEVED).reshape(len(tasks), rollouts)
    out = []
    for e in range(len(tasks)):
        reached = [state_of(int(x)) for x in sid[e * rollouts : (e + 1) * rollouts][achieved[e]]]
        out.append((len(reached) / rollouts, reached))
    return out
