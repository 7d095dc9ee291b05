"""Robust DP: exact on degenerate sets, sound on sampled ones (the certificate's oracle tests)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec.certificate.confidence import ConfidenceSets, confidence_sets
from marl_spec.certificate.robust_dp import robust_bounds, value_bounds_of_machine
from marl_spec.evaluation import exact_scores
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.spectrl.reward_machine import reward_machine

from .random_games import RandomPolicy, TableGame, true_model


def exact_gains(game: TableGame, policy: RandomPolicy) -> tuple[dict[str, float], dict[str, float]]:
    ev = exact_scores(game, game.specs(), policy)
    return ev.scores, ev.best_response


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), mixed=st.booleans())
def test_point_sets_reproduce_the_exact_evaluator(seed: int, mixed: bool) -> None:
    game = TableGame(seed, states=5, branching=3, horizon=3)
    policy = RandomPolicy(seed, mixed=mixed)
    model, sets = true_model(game)
    machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
    bounds = robust_bounds(model, sets, policy, machines)
    scores, brs = exact_gains(game, policy)
    for b, agent in zip(bounds, game.possible_agents):
        assert b.on_policy == pytest.approx(scores[agent], abs=1e-9)
        assert b.deviation == pytest.approx(brs[agent], abs=1e-9)


def sampled_bounds(
    seed: int, k: int, p: float, *, rare: float = 0.0, weights: bool = True
) -> tuple[TableGame, RandomPolicy, list]:
    game = TableGame(seed, states=5, branching=3, horizon=3, rare=rare)
    policy = RandomPolicy(seed)
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    model = bfs_estimate(sampler, samples_per_pair=k, horizon=game.horizon, split=max(1, k // 10))
    sets = confidence_sets(model, p)
    machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
    return game, policy, robust_bounds(model, sets, policy, machines, weights=weights)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([20, 100, 400]))
def test_bounds_contain_the_true_values(seed: int, k: int) -> None:
    """On random games and policies: L_j ≤ J_j and U_j ≥ br_j (expected: always; allowed: rate ≤ p)."""
    game, policy, bounds = sampled_bounds(seed, k, 0.05, rare=0.06)
    scores, brs = exact_gains(game, policy)
    for b, agent in zip(bounds, game.possible_agents):
        assert b.on_policy <= scores[agent] + 1e-12
        assert b.deviation >= brs[agent] - 1e-12
        assert b.gain >= brs[agent] - scores[agent] - 1e-12


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([20, 100]))
def test_bounds_without_pair_weights_are_the_same_bounds(seed: int, k: int) -> None:
    """Leaving out what only decides where to sample leaves L_j and U_j the same, bit for bit."""
    _, _, full = sampled_bounds(seed, k, 0.05, rare=0.06)
    _, _, bare = sampled_bounds(seed, k, 0.05, rare=0.06, weights=False)
    assert [(b.on_policy, b.deviation) for b in bare] == [(b.on_policy, b.deviation) for b in full]
    assert all(len(b.pair_weight) == 0 for b in bare) and any(len(b.pair_weight) for b in full)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), chunk=st.sampled_from([1, 5, 17]), cached=st.booleans())
def test_rows_solved_in_blocks_give_the_same_bounds(seed: int, chunk: int, cached: bool) -> None:
    """Blocks of rows, and deviation rows rebuilt per call (as on large problems), change nothing."""
    from marl_spec.certificate import robust_dp

    _, _, whole = sampled_bounds(seed, 100, 0.05, rare=0.06)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(robust_dp, "_CHUNK", chunk)
        if not cached:
            m.setattr(robust_dp, "_CACHED_ENTRIES", -1)
        _, _, blocks = sampled_bounds(seed, 100, 0.05, rare=0.06)
    for a, b in zip(whole, blocks):
        assert (a.on_policy, a.deviation) == pytest.approx((b.on_policy, b.deviation), abs=1e-12)
        np.testing.assert_allclose(a.pair_weight, b.pair_weight, atol=1e-6)


def test_point_estimates_are_not_a_bound() -> None:
    """The mutation 'use P̃ itself as the set' breaks the containment on some of the same games,
    so the containment test above has teeth."""
    violated = 0
    for seed in range(40):
        game = TableGame(seed, states=5, branching=3, horizon=3, rare=0.06)
        policy = RandomPolicy(seed)
        sampler = Sampler(game, rng=np.random.default_rng(seed))
        model = bfs_estimate(sampler, samples_per_pair=20, horizon=game.horizon, split=2)
        _, exact_sets = true_model(game)
        ptr, cells, probs = [0], [], []
        for s in range(model.num_states):
            for a in range(model.num_joint_actions):
                c = model.counts[s][a]
                cells += model.next_states[s][a].tolist()
                probs += (c / c.sum()).tolist()
                ptr.append(len(cells))
        n = len(ptr) - 1
        point = ConfidenceSets(np.array(ptr), np.array(cells, dtype=np.int64), np.array(probs), np.array(probs),
                               np.zeros(n), np.zeros(n), np.ones(n, dtype=np.int64), 0.0, None)
        machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
        bounds = robust_bounds(model, point, policy, machines)
        scores, brs = exact_gains(game, policy)
        violated += any(
            b.deviation < brs[a] - 1e-9 or b.on_policy > scores[a] + 1e-9 for b, a in zip(bounds, game.possible_agents)
        )
    assert violated > 0


def test_bounds_tighten_with_samples_on_a_deterministic_game() -> None:
    """With deterministic transitions the sets collapse like log(1/δ)/n: ε̄ → exact gain."""
    gaps = []
    for k in (50, 500, 5000):
        game = TableGame(3, states=5, branching=1, horizon=3)
        policy = RandomPolicy(3)
        sampler = Sampler(game, rng=np.random.default_rng(0))
        model = bfs_estimate(sampler, samples_per_pair=k, horizon=game.horizon, split=1)
        machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
        bounds = robust_bounds(model, confidence_sets(model, 0.05), policy, machines)
        scores, brs = exact_gains(game, policy)
        gaps.append(max(b.gain - (brs[a] - scores[a]) for b, a in zip(bounds, game.possible_agents)))
    assert all(g >= -1e-12 for g in gaps)
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.01


def test_machine_value_bounds() -> None:
    game = TableGame(0)
    rm = reward_machine(game.specs()["a0"])
    lo, hi = value_bounds_of_machine(rm)
    for q in rm.states:
        if rm.dead == q:
            assert hi[q] == 0.0
        assert lo[q] <= hi[q]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), maximize=st.booleans())
def test_inner_problems_match_linear_programming(seed: int, maximize: bool) -> None:
    """The greedy inner min/max over box ∩ simplex and over L1 ball ∩ simplex equal the LP optimum,
    row by row, when several rows (with tied values) are solved in one call."""
    from scipy.optimize import linprog

    from marl_spec.certificate.robust_dp import RobustStep, l1_rows, robust_rows

    gen = np.random.default_rng(seed)
    sign = -1.0 if maximize else 1.0
    num_rows = int(gen.integers(1, 5))
    ks = gen.integers(1, 7, size=num_rows)  # cells per row, the last one the rest cell
    pool = np.array([0.0, 0.5, 1.0, gen.random()])  # values drawn from a few, so rows have ties
    vs = [pool[gen.integers(0, 4, size=k)] if gen.random() < 0.5 else gen.random(k) for k in ks]
    freqs = [gen.dirichlet(np.ones(k)) for k in ks]
    los = [np.clip(f - gen.random(len(f)) * 0.2, 0, 1) for f in freqs]
    his = [np.clip(f + gen.random(len(f)) * 0.2, 0, 1) for f in freqs]
    radii = gen.random(num_rows) * 0.5
    # box ∩ simplex: the greedy of robust_rows, through a step with one row (and one pair) per row
    ptr = np.concatenate([[0], np.cumsum(ks - 1)])
    cat = lambda xs: np.concatenate([x[:-1] for x in xs])  # noqa: E731  (the observed cells)
    step = RobustStep(
        np.arange(num_rows),
        np.arange(num_rows),
        np.ones(num_rows),
        ptr,
        np.zeros(ptr[-1], dtype=np.int64),
        np.arange(ptr[-1]),
    )
    sets = ConfidenceSets(
        ptr,
        np.arange(ptr[-1]),
        cat(los),
        cat(his),
        np.array([x[-1] for x in los]),
        np.array([x[-1] for x in his]),
        np.ones(num_rows, dtype=np.int64),
        0.05,
        None,
    )
    got, _, _ = robust_rows(step, sets, cat(vs)[:, None], np.array([x[-1] for x in vs])[:, None], maximize=maximize)
    rows = np.repeat(np.arange(num_rows), ks)
    l1 = l1_rows(rows, np.concatenate(vs), np.concatenate(freqs), radii / 2, num_rows, maximize=maximize)
    for i, (k, v, freq, lo, hi, r) in enumerate(zip(ks, vs, freqs, los, his, radii)):
        lp = linprog(sign * v, A_eq=np.ones((1, k)), b_eq=[1.0], bounds=list(zip(lo, hi)), method="highs")
        assert lp.status == 0
        assert got[i, 0] == pytest.approx(sign * lp.fun, abs=1e-9)
        # L1 ball ∩ simplex: variables q and d ≥ |q − p̂|
        c = np.concatenate([sign * v, np.zeros(k)])
        a_ub = np.block([[np.eye(k), -np.eye(k)], [-np.eye(k), -np.eye(k)], [np.zeros((1, k)), np.ones((1, k))]])
        b_ub = np.concatenate([freq, -freq, [r]])
        a_eq = np.concatenate([np.ones(k), np.zeros(k)])[None, :]
        lp = linprog(
            c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0], bounds=[(0, 1)] * k + [(0, None)] * k, method="highs"
        )
        assert lp.status == 0
        assert l1[i] == pytest.approx(sign * lp.fun, abs=1e-9)


class _Hiding:
    """A policy as given, without some optional methods (by default ``lumped_next_memories``:
    the robust DP's nodes are then (s, m) for every memory m π ⋈ τ tells apart)."""

    def __init__(self, policy: object, hidden: tuple[str, ...] = ("lumped_next_memories",)) -> None:
        self._policy, self._hidden = policy, hidden

    def __getattr__(self, name: str) -> object:
        if name in self._hidden:
            raise AttributeError(name)
        return getattr(self._policy, name)


def _Unlumped(policy: object) -> _Hiding:
    return _Hiding(policy)


def test_lumped_memories_and_tracked_columns_give_the_same_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """π ⋈ τ forgets the punishers' RM states once someone deviated: the same bounds and weights
    as on the full memories (τ reads only the deviator's q), on fewer nodes."""
    import games
    from marl_spec.certificate import robust_dp
    from marl_spec.search import high_nash_search
    from marl_spec.search.estimation import adaptive as adaptive_estimation

    seen = []
    certify = adaptive_estimation.certify

    def spy(model, policy, machines, **kwargs):  # type: ignore[no-untyped-def]
        seen.append((model, kwargs["sets"], policy))
        return certify(model, policy, machines, **kwargs)

    monkeypatch.setattr(adaptive_estimation, "certify", spy)
    sc = games.scenario("intersection", 1)  # three agents, mixed punishments
    high_nash_search(sc.game, sc.specs, seed=0, sample_budget="certify")  # a model where the bounds are tight
    monkeypatch.undo()
    model, sets, policy = seen[-1]
    lumped = robust_dp.RobustProblem.build(model, sets, policy)
    full = robust_dp.RobustProblem.build(model, sets, _Unlumped(policy))
    assert len(lumped.graph.node_state) < len(full.graph.node_state)
    a = robust_bounds(model, sets, policy, policy.machines, problem=lumped)
    b = robust_bounds(model, sets, policy, policy.machines, problem=full)
    # and every column q of the value table, not only the q_j each node's memory has read
    every_q = _Hiding(policy, ("lumped_next_memories", "reward_machine_state"))
    c = robust_bounds(
        model, sets, every_q, policy.machines, problem=robust_dp.RobustProblem.build(model, sets, every_q)
    )
    assert all(x.deviation < 0.99 for x in a[:2])  # informative deviation bounds, not the trivial 1
    for x, y, z in zip(a, b, c):
        assert (x.on_policy, x.deviation) == pytest.approx((y.on_policy, y.deviation), abs=1e-12)
        assert (x.on_policy, x.deviation) == pytest.approx((z.on_policy, z.deviation), abs=1e-12)
        np.testing.assert_allclose(x.pair_weight, y.pair_weight, rtol=1e-4, atol=1e-9)
        np.testing.assert_allclose(x.pair_weight, z.pair_weight, rtol=1e-4, atol=1e-9)  # float32 sums in another order


def test_lumped_memories_leave_the_exact_evaluation_unchanged() -> None:
    import games
    from marl_spec.search import high_nash_search

    sc = games.scenario("intersection", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0, sample_budget=1)
    lumped = exact_scores(sc.game, sc.specs, result.policy)
    full = exact_scores(sc.game, sc.specs, _Unlumped(result.policy))
    assert lumped.scores == pytest.approx(full.scores, abs=1e-12)
    assert lumped.best_response == pytest.approx(full.best_response, abs=1e-12)
    assert max(full.best_response[a] - full.scores[a] for a in sc.specs) > 1e-3  # some deviation gains something


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), descending=st.booleans())
def test_row_order_is_the_two_key_sort(seed: int, descending: bool) -> None:
    """The packed single-key sort gives exactly lexsort((±round(v, 12), rows)), ties and all."""
    from marl_spec.certificate.robust_dp import row_order

    gen = np.random.default_rng(seed)
    n = int(gen.integers(1, 400))
    rows = gen.integers(0, 40, n)
    v = (
        gen.choice([0.0, 1.0, 0.5, 1 / 3, 0.25 + 1e-14, 0.25], n)
        + gen.random(n) * (gen.random(n) < 0.5)
        - 0.2 * (gen.random(n) < 0.1)
    )
    key = np.round(v, 12)
    want = np.lexsort((-key if descending else key, rows))
    np.testing.assert_array_equal(row_order(rows, v, descending=descending), want)


def test_rows_of_one_body_are_merged_unless_their_tags_differ() -> None:
    """``distinct_rows``: one row per (body, tag), standing for the first of its rows; each row
    keeps its own copy of its body's entries in ``rows_of``."""
    from marl_spec.certificate.robust_dp import RobustStep, distinct_rows, rows_of

    # rows 0, 1, 3 share body 0 (cells 0, 1), row 2 has body 1 (cell 2)
    step = RobustStep(
        np.array([5, 6, 7, 8]),
        np.array([0, 0, 1, 0]),
        np.zeros(4),
        np.array([0, 2, 3]),
        np.array([10, 11, 12]),
        np.array([0, 1, 2]),
        np.array([0, 0, 1, 0]),
    )
    own, entry_row = rows_of(step, np.arange(4))
    np.testing.assert_array_equal(own.entry_node, [10, 11, 10, 11, 12, 10, 11])
    np.testing.assert_array_equal(entry_row, [0, 0, 1, 1, 2, 3, 3])
    sub, _, inv = distinct_rows(step, np.array([1, 2, 3]))
    np.testing.assert_array_equal(sub.row_node, [6, 7])
    np.testing.assert_array_equal(inv, [0, 1, 0])
    sub, _, inv = distinct_rows(step, np.arange(4), tag=np.array([0, 1, 0, 1]))
    np.testing.assert_array_equal(sub.row_node, [5, 6, 7])
    np.testing.assert_array_equal(inv, [0, 1, 2, 1])
    np.testing.assert_array_equal(sub.entry_node, [10, 11, 10, 11, 12])
