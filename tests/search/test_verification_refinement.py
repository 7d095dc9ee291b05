"""Where ``sample_budget="verify"`` samples: the occupancy of π's run and of a mixture of every
agent's deviations (checked against a brute-force walk over histories), times how loose each pair is."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec.certificate.confidence import confidence_sets
from marl_spec.certificate.robust_dp import RobustProblem
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.search.adaptive_estimation import AdaptiveRule, verification_occupancy, verification_refinements

from ..certificate.random_games import RandomPolicy, TableGame
from ..certificate.test_robust_dp import true_model


def brute_force(game: TableGame, policy: RandomPolicy, model) -> tuple[dict, list[dict]]:
    """The occupancies by walking every history of the true model: π's run; and per agent j, a first
    deviation at a step uniform over H to an alternative uniform over j's others, then j uniform."""
    horizon, n = game.horizon, game.n_actions
    run: dict[tuple[int, int], float] = defaultdict(float)
    dev: list[dict[tuple[int, int], float]] = [defaultdict(float) for _ in range(2)]

    def pair(s: int, a: tuple[int, int]) -> tuple[int, int]:
        return model.index[s], model.joint_action_index(a)

    def walk(t: int, s: int, m, mass: float, mode: int | None) -> None:
        if t == horizon or mass == 0.0:
            return
        dist = {tuple(int(x) for x in a): p for a, p in policy.action_distribution(m, s, t).items() if p > 0}

        def follow(a: tuple[int, int], w: float, nxt_mode: int | None) -> None:
            for x, p in game.transition_distribution(s, a).items():
                walk(t + 1, x, policy.next_memory(m, s, a, x, t), w * p, nxt_mode)

        if mode is None:
            for a, p in dist.items():
                run[pair(s, a)] += mass * p
                follow(a, mass * p, None)
        for j in range(2):
            if mode is not None and mode != j:
                continue
            marg: dict[int, float] = defaultdict(float)
            for a, p in dist.items():
                marg[a[1 - j]] += p
            for other, p in marg.items():
                for aj in range(n):
                    a = (aj, other) if j == 0 else (other, aj)
                    if mode is None:
                        if a in dist:
                            continue
                        w = mass * p / ((n - 1) * horizon)
                    else:
                        w = mass * p / n
                    dev[j][pair(s, a)] += w
                    follow(a, w, j)

    walk(0, game.initial_state, policy.initial_memory(), 1.0, None)
    return run, dev


def dense(d: dict[tuple[int, int], float], model) -> np.ndarray:
    out = np.zeros(model.num_states * model.num_joint_actions)
    for (s, a), w in d.items():
        out[s * model.num_joint_actions + a] += w
    return out


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), mixed=st.booleans())
def test_occupancies_match_a_walk_over_histories(seed: int, mixed: bool) -> None:
    game = TableGame(seed, states=5, branching=3, horizon=3)
    policy = RandomPolicy(seed, mixed=mixed)
    model, sets = true_model(game)
    problem = RobustProblem.build(model, sets, policy)
    d_run, d_dev = verification_occupancy(problem, sets)
    run, dev = brute_force(game, policy, model)
    np.testing.assert_allclose(d_run, dense(run, model), atol=1e-12)
    for j in range(2):
        np.testing.assert_allclose(d_dev[j], dense(dev[j], model), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_process_has_mass_one_per_step(seed: int) -> None:
    """π's run has mass 1 at every step; with a deterministic π, the deviation mixture has mass
    (t + 1)/H at step t (t/H already deviated, 1/H deviating now): (H + 1)/2 in all."""
    game = TableGame(seed, states=5, branching=3, horizon=4)
    model, sets = true_model(game)
    problem = RobustProblem.build(model, sets, RandomPolicy(seed, mixed=False))
    d_run, d_dev = verification_occupancy(problem, sets)
    assert d_run.sum() == pytest.approx(game.horizon)
    for d in d_dev:
        assert d.sum() == pytest.approx((game.horizon + 1) / 2)


def test_refinements_stay_on_levels_within_room_and_on_the_verified_pairs() -> None:
    game = TableGame(3, states=6, branching=3, horizon=3, rare=0.06)
    policy = RandomPolicy(3, mixed=False)
    rule = AdaptiveRule()
    sampler = Sampler(game, rng=np.random.default_rng(3))
    model = bfs_estimate(sampler, samples_per_pair=rule.base, horizon=game.horizon, split=rule.split, levels=rule.levels)
    sets = confidence_sets(model, 0.05)
    problem = RobustProblem.build(model, sets, policy)
    d_run, d_dev = verification_occupancy(problem, sets)
    support = (d_run + np.sum(d_dev, axis=0)) > 0
    room = 3 * rule.base * 10
    extra = verification_refinements(problem, sets, model, rule=rule, room=room)
    assert extra and sum(extra.values()) <= room
    for (s, a), n in extra.items():
        assert support[s * model.num_joint_actions + a]
        assert rule.base + n in rule.levels
    # pairs off every verified process get nothing, however loose they are
    assert not support.all()
