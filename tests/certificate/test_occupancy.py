"""Where VERIFYNASH's values depend on M̃ (``certificate.occupancy``): the occupancy of π's run and of a
mixture of every agent's deviations, checked against a brute-force walk over histories, and the one
read from π's support graph against the one over the robust DP's graph."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec.certificate.occupancy import candidate_occupancy, verification_occupancy
from marl_spec.certificate.robust_dp import RobustProblem
from marl_spec.search.verify import nash_policy_of

from .random_games import RandomPolicy, TableGame, true_model, verified_on_an_estimate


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


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20]))
def test_candidate_occupancy_equals_the_occupancy_on_the_robust_graph_of_pi_join_tau(
    seed: int, actions: int, base: int
) -> None:
    """The occupancy read from π's support graph and τ's tables equals the one walked over the rows of
    the robust DP's graph of π ⋈ τ, on estimated models with held-out draws (cells ⊂ successors)."""
    punishment, verdict, sets = verified_on_an_estimate(seed, actions, base)
    problem = RobustProblem.build(punishment.model, sets, nash_policy_of(verdict, punishment))
    want_run, want_dev = verification_occupancy(problem, sets)
    got_run, got_dev = candidate_occupancy(verdict.support, punishment, sets)
    np.testing.assert_allclose(got_run, want_run, atol=1e-12)
    for got, want in zip(got_dev, want_dev):
        np.testing.assert_allclose(got, want, atol=1e-12)
