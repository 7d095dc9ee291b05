"""The vectorized edge learner (marl_spec.learning.qlearning / .vectorized): the tabulated
monitor against the Python monitor, the exact step budget, determinism, the early exit, and
statistical agreement with the sequential reference implementation."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import games
from marl_spec.graph.abstract import abstract_graph
from marl_spec.graph.product import EdgeMonitor, EdgeStatus, product_graph
from marl_spec.learning.policies import EdgePolicy
from marl_spec.learning.qlearning import QLearningConfig, learn_edge_policy, reach_distribution
from marl_spec.learning.vectorized import IndexedMonitor, collision_update, stacked_collision_update
from marl_spec.markov.sampler import Sampler
from marl_spec.types import EnvState

from .sequential import learn_edge_policy_sequential, reach_distribution_sequential


def _setup(name: str, spec: int, seed: int = 0):
    sc = games.scenario(name, spec)
    sampler = Sampler(sc.game, rng=np.random.default_rng(seed))
    pg = product_graph({a: abstract_graph(s) for a, s in sc.specs.items()})
    return sc.game, sampler, pg


def _edge(pg, target):
    return pg.monitor((pg.initial, target))


_MODELS: dict[int, dict] = {}


def exact_success(
    game, sampler: Sampler, monitor: EdgeMonitor, policy: EdgePolicy, starts: list[EnvState], cap: int
) -> float:
    """Pr[π_e achieves e within ``cap`` steps], averaged over ``starts``, on the true model."""
    model = _MODELS.setdefault(id(game), {})

    def successors(s: EnvState, a: int) -> list[tuple[EnvState, float]]:
        out = model.get((s, a))
        if out is None:
            out = model[(s, a)] = list(game.transition_distribution(s, sampler.joint_actions[a]).items())
        return out

    @functools.cache
    def bits(s: EnvState) -> int:
        return monitor.features(s)

    @functools.cache
    def step(m: tuple[int, ...], s2: EnvState) -> tuple[tuple[int, ...], EdgeStatus]:
        m2 = monitor.step_bits(m, bits(s2))
        return m2, monitor.status(m2)

    @functools.cache
    def value(s: EnvState, m: tuple[int, ...], k: int) -> float:
        total = 0.0
        for s2, p in successors(s, policy.action(s, m)):
            m2, st = step(m, s2)
            if st is EdgeStatus.ACHIEVED:
                total += p
            elif st is EdgeStatus.RUNNING and k > 1:
                total += p * value(s2, m2, k - 1)
        return total

    out = []
    for s in starts:
        m = monitor.start_bits(bits(s))
        st = monitor.status(m)
        out.append(float(st is EdgeStatus.ACHIEVED) if st is not EdgeStatus.RUNNING else value(s, m, cap))
    return float(np.mean(out))


# --- the tabulated monitor ------------------------------------------------------------------

@pytest.mark.parametrize(("name", "spec"), [("intersection", 1), ("gridworld", 3)])
def test_indexed_monitor_matches_the_python_monitor_on_random_trajectories(name: str, spec: int) -> None:
    _, sampler, pg = _setup(name, spec)
    rng = np.random.default_rng(7)
    n_actions = len(sampler.joint_actions)
    # random start states: the initial state and states along random walks from it
    starts = [sampler.initial_state]
    s = sampler.initial_state
    for _ in range(30):
        s = sampler.sample(s, sampler.joint_actions[int(rng.integers(n_actions))])
        starts.append(s)
    checked = 0
    for u, v in pg.graph.edges:
        monitor = pg.monitor((u, v))
        cache: dict[EnvState, int] = {}
        mon = IndexedMonitor(monitor, sampler.state_of, lambda st, c=cache, m=monitor: c.setdefault(st, m.features(st)))
        for k in range(12):
            traj = [starts[int(rng.integers(len(starts)))]]
            for _ in range(15):
                traj.append(sampler.sample(traj[-1], sampler.joint_actions[int(rng.integers(n_actions))]))
            sids = np.array([sampler.index(x) for x in traj], dtype=np.int64)
            mid = mon.start(sids[:1])
            m = monitor.start(traj[0])
            for j in range(len(traj)):
                if j:
                    mid = mon.step(mid, sids[j : j + 1])
                    m = monitor.step(m, traj[j])
                assert mon.table.states[int(mid[0])] == m
                assert mon.status[int(mid[0])] == int(monitor.status(m))
                checked += 1
        assert cache == {x: monitor.features(x) for x in cache}  # the caller's feature cache is filled
    assert checked > 1000


def test_collision_update_is_c_sequential_updates_towards_the_mean() -> None:
    table = np.zeros((3, 2))
    collision_update(
        table, np.array([0, 2, 0, 1, 0]), np.array([1, 0, 1, 1, 1]), np.array([1.0, 0.5, 0.0, 2.0, 0.5]), 0.1
    )
    assert table[0, 1] == pytest.approx((1 - 0.9**3) * 0.5)
    assert table[2, 0] == pytest.approx(0.05) and table[1, 1] == pytest.approx(0.2)
    assert table[0, 0] == table[1, 0] == table[2, 1] == 0.0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 12), st.integers(0, 2**32 - 1))
def test_stacked_collision_update_is_the_per_learner_update_bit_for_bit(learners: int, batch: int, seed: int) -> None:
    gen = np.random.default_rng(seed)
    rows_n, actions_n = int(gen.integers(1, 4)), int(gen.integers(1, 4))  # few entries: collisions are common
    table = gen.normal(size=(learners, rows_n, actions_n))
    rows = gen.integers(rows_n, size=(learners, batch))
    actions = gen.integers(actions_n, size=(learners, batch))
    targets = gen.normal(size=(learners, batch))
    alpha = float(gen.uniform(0.01, 0.99))
    expected = table.copy()
    for i in range(learners):
        collision_update(expected[i], rows[i], actions[i], targets[i], alpha)
    stacked_collision_update(table, rows, actions, targets, alpha)
    assert table.tobytes() == expected.tobytes()


# --- budget, determinism, early exit --------------------------------------------------------

@pytest.mark.parametrize("envs", [None, 1, 7, 256])
def test_exactly_edge_steps_simulator_steps(envs: int | None) -> None:
    _, sampler, pg = _setup("intersection", 1)
    monitor = _edge(pg, (1, 1, 0))
    before = sampler.steps
    policy = learn_edge_policy(
        sampler, monitor, [sampler.initial_state], config=QLearningConfig(edge_steps=1237), default=0,
        rng=np.random.default_rng(0), envs=envs,
    )
    assert policy.steps == 1237 and sampler.steps - before == 1237


def test_same_seed_same_policy_and_reach_distribution() -> None:
    runs = []
    for _ in range(2):
        _, sampler, pg = _setup("intersection", 1, seed=5)
        monitor = _edge(pg, (1, 1, 0))
        rng = np.random.default_rng(11)
        cache: dict[EnvState, int] = {}
        policy = learn_edge_policy(
            sampler, monitor, [sampler.initial_state], config=QLearningConfig(edge_steps=5000), default=0, rng=rng,
            feature_cache=cache,
        )
        success, reached = reach_distribution(
            sampler, monitor, policy, [sampler.initial_state], rollouts=300, cap=20, rng=rng, feature_cache=cache,
        )
        runs.append((policy.table, policy.steps, success, reached, sampler.steps))
    assert runs[0] == runs[1]
    assert runs[0][0] and 0.0 < runs[0][2] <= 1.0


def test_nothing_to_learn_when_every_start_decides_the_edge() -> None:
    _, sampler, pg = _setup("intersection", 1)
    monitor = _edge(pg, (0, 0, 1))
    rng = np.random.default_rng(2)
    seen, s = [], sampler.initial_state
    for _ in range(400):  # random walks; keep the states at which the edge is already decided
        s = sampler.sample(s, sampler.joint_actions[int(rng.integers(len(sampler.joint_actions)))])
        seen.append(s)
        if len(seen) % 20 == 0:
            s = sampler.initial_state
    starts = [x for x in seen if monitor.status(monitor.start(x)) is not EdgeStatus.RUNNING]
    assert starts
    before = sampler.steps
    config = QLearningConfig(edge_steps=5000)
    vec = learn_edge_policy(sampler, monitor, starts, config=config, default=3, rng=np.random.default_rng(0))
    seq = learn_edge_policy_sequential(sampler, monitor, starts, config=config, default=3, rng=np.random.default_rng(0))
    assert vec.table == seq.table == {} and vec.steps == seq.steps == 0 and vec.default == 3
    assert sampler.steps == before
    # one undecided start among them: learning happens, on the full budget
    vec = learn_edge_policy(
        sampler,
        monitor,
        [*starts, sampler.initial_state] if len(starts) > 9 else [sampler.initial_state],
        config=config,
        default=3,
        rng=np.random.default_rng(0),
    )
    assert vec.steps == 5000 or len(starts) > 9


# --- statistical agreement with the sequential reference ------------------------------------

AGREEMENT = [
    # (game, spec, edge target from the initial vertex, edge_steps, seeds, tolerance on the mean)
    ("intersection", 1, (1, 1, 0), 20_000, 6, 0.03),
    ("intersection", 1, (0, 0, 1), 20_000, 6, 0.03),
    ("gridworld", 1, (0, 1), 60_000, 6, 0.08),
]


@pytest.mark.parametrize(("name", "spec", "target", "steps", "seeds", "tol"), AGREEMENT)
def test_vectorized_and_sequential_learn_the_same_edge_success(name, spec, target, steps, seeds, tol) -> None:
    """Mean exact success probability of the learned π_e over ``seeds`` runs of each learner.

    Per-run standard deviations (measured over 12-40 seeds): intersection ≈ 0.002-0.02 at 20k
    steps (both ≈ 0.99), gridworld φ1 ≈ 0.06 at 60k steps (both ≈ 0.86), so the tolerances are
    ≈ 3 standard errors of the difference of the means."""
    game, sampler, pg = _setup(name, spec)
    monitor = _edge(pg, target)
    config = QLearningConfig(edge_steps=steps)
    starts = [sampler.initial_state]
    means = {}
    for label, learn in (("sequential", learn_edge_policy_sequential), ("vectorized", learn_edge_policy)):
        values = [
            exact_success(game, sampler, monitor,
                          learn(sampler, monitor, starts, config=config, default=0, rng=np.random.default_rng(100 + k)),
                          starts, config.episode_cap)
            for k in range(seeds)
        ]
        means[label] = float(np.mean(values))
    assert means["vectorized"] == pytest.approx(means["sequential"], abs=tol), means


def test_vectorized_reach_distribution_agrees_with_sequential_rollouts() -> None:
    game, sampler, pg = _setup("intersection", 1)
    monitor = _edge(pg, (1, 1, 0))
    starts = [sampler.initial_state]
    # a mediocre policy (few steps), so that success is far from 0 and 1
    policy = learn_edge_policy_sequential(sampler, monitor, starts, config=QLearningConfig(edge_steps=300), default=0,
                                          rng=np.random.default_rng(3))
    truth = exact_success(game, sampler, monitor, policy, starts, 20)
    n = 4000
    sv, rv = reach_distribution(sampler, monitor, policy, starts, rollouts=n, cap=20, rng=np.random.default_rng(1))
    ss, rs = reach_distribution_sequential(
        sampler, monitor, policy, starts, rollouts=n, cap=20, rng=np.random.default_rng(1)
    )
    sd = max(np.sqrt(truth * (1 - truth) / n), 1e-3)
    assert abs(sv - truth) < 4 * sd and abs(ss - truth) < 4 * sd
    assert len(rv) == round(sv * n)
    # reach states: the same distribution (each state's frequency within binomial noise)
    for state in set(rv) | set(rs):
        pv, ps = rv.count(state) / n, rs.count(state) / n
        assert abs(pv - ps) < 5 * np.sqrt(max(pv, ps, 1 / n) / n)


class _NoVectorizedSimulator:
    """A game seen without ``sample_indexed``: the sampler falls back to single steps."""

    def __init__(self, game) -> None:
        self._game = game

    def __getattr__(self, name: str):
        if name in ("sample_indexed", "state_index", "state_of"):
            raise AttributeError(name)
        return getattr(self._game, name)


def test_games_without_a_vectorized_simulator_learn_on_the_same_budget() -> None:
    results = []
    for wrap in (False, True):
        sc = games.scenario("intersection", 1)
        game = _NoVectorizedSimulator(sc.game) if wrap else sc.game
        sampler = Sampler(game, rng=np.random.default_rng(0))
        assert sampler.vectorized is not wrap
        pg = product_graph({a: abstract_graph(s) for a, s in sc.specs.items()})
        monitor = _edge(pg, (1, 1, 0))
        starts = [sampler.initial_state]
        policy = learn_edge_policy(sampler, monitor, starts, config=QLearningConfig(edge_steps=20_000), default=0,
                                   rng=np.random.default_rng(4))
        success, reached = reach_distribution(
            sampler, monitor, policy, starts, rollouts=200, cap=20, rng=np.random.default_rng(5)
        )
        assert policy.steps == 20_000 and len(reached) == round(success * 200)
        results.append(exact_success(sc.game, sampler, monitor, policy, starts, 20))
    assert min(results) > 0.95
