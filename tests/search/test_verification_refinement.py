"""Where ``sample_budget="verify"`` samples: the occupancy of π's run and of a mixture of every
agent's deviations (checked against a brute-force walk over histories), times how loose each pair is."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec.certificate.confidence import confidence_sets
from marl_spec.certificate.robust_dp import RobustProblem, robust_bounds
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.search import Candidate, verify_candidate
from marl_spec.search.adaptive_estimation import (
    AdaptiveRule,
    candidate_occupancy,
    nash_policy_of,
    verification_occupancy,
    verification_refinements,
)
from marl_spec.search.robust_join import robust_problem_of
from marl_spec.spectrl.reward_machine import reward_machine

from ..certificate.random_games import HashedPlan, RandomPolicy, TableGame, true_model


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
    model = bfs_estimate(
        sampler, samples_per_pair=rule.base, horizon=game.horizon, split=rule.split, levels=rule.levels
    )
    sets = confidence_sets(model, 0.05)
    problem = RobustProblem.build(model, sets, policy)
    d_run, d_dev = verification_occupancy(problem, sets)
    support = (d_run + np.sum(d_dev, axis=0)) > 0
    room = 3 * rule.base * 10
    extra = verification_refinements((d_run, d_dev), sets, model, rule=rule, room=room)
    assert extra and sum(extra.values()) <= room
    for (s, a), n in extra.items():
        assert support[s * model.num_joint_actions + a]
        assert rule.base + n in rule.levels
    # pairs off every verified process get nothing, however loose they are
    assert not support.all()


def _verified_on_an_estimate(seed: int, actions: int, base: int) -> tuple[PunishmentGames, Any, Any]:
    """A random table game estimated with ``base`` draws per pair (a tenth fixing the cells, the rest
    held out), its punishment games, a ``HashedPlan`` candidate's verdict and the confidence sets."""
    game = TableGame(seed, states=6, actions=actions, branching=3, horizon=4, rare=0.1)
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    model = bfs_estimate(sampler, samples_per_pair=base, horizon=game.horizon, split=max(1, base // 10), levels=(base,))
    specs = game.specs()
    punishment = PunishmentGames.solve(model, [reward_machine(specs[a]) for a in game.possible_agents], ZeroSumSolver())
    verdict = verify_candidate(
        Candidate("test", 0, HashedPlan(seed, actions), 0.0, {}), punishment, epsilon=0.05, delta=0.01
    )
    return punishment, verdict, confidence_sets(model, 0.05)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20]))
def test_candidate_occupancy_equals_the_occupancy_on_the_robust_graph_of_pi_join_tau(
    seed: int, actions: int, base: int
) -> None:
    """The occupancy read from π's support graph and τ's tables equals the one walked over the rows of
    the robust DP's graph of π ⋈ τ, on estimated models with held-out draws (cells ⊂ successors)."""
    punishment, verdict, sets = _verified_on_an_estimate(seed, actions, base)
    problem = RobustProblem.build(punishment.model, sets, nash_policy_of(verdict, punishment))
    want_run, want_dev = verification_occupancy(problem, sets)
    got_run, got_dev = candidate_occupancy(verdict.support, punishment, sets)
    np.testing.assert_allclose(got_run, want_run, atol=1e-12)
    for got, want in zip(got_dev, want_dev):
        np.testing.assert_allclose(got, want, atol=1e-12)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20, 2000]))
def test_the_robust_graph_listed_from_the_support_graph_gives_the_forward_pass_bounds(
    seed: int, actions: int, base: int
) -> None:
    """``robust_problem_of`` (π ⋈ τ's nodes from VERIFYNASH's support graph) and ``RobustProblem.build``
    (the forward pass over any policy) give the same L_j, U_j, pair weights and occupancies."""
    punishment, verdict, sets = _verified_on_an_estimate(seed, actions, base)
    model, machines = punishment.model, punishment.machines
    policy = nash_policy_of(verdict, punishment)
    generic = RobustProblem.build(model, sets, policy)
    listed = robust_problem_of(verdict.support, punishment, sets, policy)
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=generic),
                         robust_bounds(model, sets, policy, machines, problem=listed)):
        assert got.on_policy == pytest.approx(want.on_policy, abs=1e-12)
        assert got.deviation == pytest.approx(want.deviation, abs=1e-12)
        np.testing.assert_allclose(got.pair_weight, want.pair_weight, atol=1e-9)
    for want, got in zip(verification_occupancy(generic, sets), verification_occupancy(listed, sets)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20]))
def test_rows_that_share_a_body_give_the_bounds_of_rows_with_their_own(seed: int, actions: int, base: int) -> None:
    """The listed graph's rows of j with one pair and one δ(q_j, s) share their successors; solving
    each such body once gives the bounds of every row solved alone, and the pair weights and
    occupancies (read row by row) are those of rows that each list their own successors."""
    _check_shared_bodies(*_verified_on_an_estimate(seed, actions, base))


def test_rows_share_bodies_on_a_small_game() -> None:
    """(The property above, on a game where j's deviations at on-policy nodes and on ⊤ nodes meet
    the same ⊤ successors: some rows do share a body.)"""
    punishment, verdict, sets = _verified_on_an_estimate(1, 3, 20)
    listed = _check_shared_bodies(punishment, verdict, sets)
    assert sum(len(st.row_node) - (len(st.entry_ptr) - 1) for st in listed.steps) > 0


def _check_shared_bodies(punishment: PunishmentGames, verdict: Any, sets: Any) -> RobustProblem:
    from marl_spec.certificate.robust_dp import rows_of

    model, machines = punishment.model, punishment.machines
    policy = nash_policy_of(verdict, punishment)
    listed = robust_problem_of(verdict.support, punishment, sets, policy)
    alone = RobustProblem(model, listed.graph, listed.layers,
                          [rows_of(step, np.arange(len(step.row_node)))[0] for step in listed.steps], listed.horizon)
    assert listed.entries == alone.entries
    for own in alone.steps:  # a body's entries are the cells of its rows' pair
        _, cells = sets.cells_of(own.row_pair)
        np.testing.assert_array_equal(own.entry_cell, cells)
    # without pair weights the listed graph's bodies are solved once each
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=alone, weights=False),
                         robust_bounds(model, sets, policy, machines, problem=listed, weights=False)):
        assert got.on_policy == pytest.approx(want.on_policy, abs=1e-12)
        assert got.deviation == pytest.approx(want.deviation, abs=1e-12)
    # with them every row is solved on its own: the same arrays, so the same bits
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=alone),
                         robust_bounds(model, sets, policy, machines, problem=listed)):
        assert (got.on_policy, got.deviation) == (want.on_policy, want.deviation)
        np.testing.assert_array_equal(got.pair_weight, want.pair_weight)
    for want, got in zip(verification_occupancy(alone, sets), verification_occupancy(listed, sets)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12)
    return listed
