"""Where adaptive estimation's rounds sample (``search.estimation.refinements``): greedy steps on the
rule's levels within the round's room, and the verification weights on the verified pairs only."""

from __future__ import annotations

import numpy as np

from marl_spec.certificate.confidence import confidence_sets
from marl_spec.certificate.occupancy import verification_occupancy
from marl_spec.certificate.robust_dp import RobustProblem
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.search.estimation.refinements import greedy_steps, verification_refinements
from marl_spec.search.estimation.rule import AdaptiveRule

from ...certificate.random_games import RandomPolicy, TableGame


def test_refinement_steps_stay_on_levels_and_within_room() -> None:
    rule = AdaptiveRule(base=50, growth=4, max_rounds=3)
    score = np.array([1.0, 0.5, 0.0, 0.2])
    n_now = np.array([50, 200, 50, 3200])
    out = greedy_steps(score, n_now, top=max(rule.levels), growth=4, room=2000)
    assert sum(n - n_now[f] for f, n in out.items()) <= 2000
    assert all(n in rule.levels for n in out.values())
    assert 2 not in out and 3 not in out  # no share, or already at the top level
    assert out[0] >= 200


def test_one_step_at_most_takes_the_best_share_per_sample() -> None:
    score = np.array([1.0, 0.9, 0.0])
    n_now = np.array([800, 50, 50])
    # pair 0 has the largest share but costs 2400 per step; pair 1 has nearly as much for 150
    assert greedy_steps(score, n_now, top=51_200, growth=4, room=10_000, max_steps=1) == {1: 200}
    # room below pair 1's step: nothing fits
    assert greedy_steps(score, n_now, top=51_200, growth=4, room=100, max_steps=1) == {}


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
