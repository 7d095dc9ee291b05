"""MAQRM (Alg. 8): learning, counting, determinism, the vectorized simulator, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import games
from marl_spec.baselines.maqrm import _update, maqrm
from marl_spec.evaluation import exact_scores
from marl_spec.markov.adapters import DeepCopyAdapter
from marl_spec.markov.sampler import Sampler
from marl_spec.policy import policy_from_json


def test_collision_update_equals_sequential_updates_with_the_mean_target() -> None:
    table = np.zeros((2, 2))
    # three hits on (0, 1) with the same target behave like three sequential updates
    _update(table, np.array([0, 0, 0, 1]), np.array([1, 1, 1, 0]), np.array([1.0, 1.0, 1.0, 2.0]), 0.5)
    assert table[0, 1] == pytest.approx(1 - 0.5**3)
    assert table[1, 0] == pytest.approx(1.0)
    assert table[0, 0] == 0.0 and table[1, 1] == 0.0


def test_vectorized_simulator_samples_the_true_model() -> None:
    sc = games.scenario("intersection", 1)
    sampler = Sampler(sc.game, rng=np.random.default_rng(3))
    s0 = sampler.initial_state
    joint = (1, 1, 1)
    aid = sampler.joint_actions.index(joint)
    n = 40_000
    ids = sampler.sample_batch(np.full(n, sampler.index(s0)), np.full(n, aid))
    assert sampler.steps == n
    freq: dict[object, float] = {}
    for sid in ids.tolist():
        s = sampler.state_of(sid)
        freq[s] = freq.get(s, 0.0) + 1.0 / n
    for s, p in sc.game.transition_distribution(s0, joint).items():
        assert abs(freq.get(s, 0.0) - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-3


def test_maqrm_single_lane_learns_the_cooperative_optimum_and_counts_its_budget() -> None:
    sc = games.scenario("single-lane", 1)
    result = maqrm(sc.game, sc.specs, seed=0, steps=600_000)
    h = sc.game.horizon
    assert result.samples["training"] == (600_000 // h) * h
    assert result.samples["evaluation"] == 500 * h
    assert result.samples["total"] == result.samples["training"] + result.samples["evaluation"]
    ev = exact_scores(sc.game, sc.specs, result.policy)
    # single lane φ1 lets every car reach its goal (cooperative optimum 1): the learners find it
    assert ev.welfare > 0.95
    assert abs(ev.welfare - result.welfare) < 0.05  # MC estimate of the same greedy policy


def test_maqrm_is_reproducible_and_round_trips_through_json() -> None:
    sc = games.scenario("intersection", 1)
    a = maqrm(sc.game, sc.specs, seed=7, steps=100_000)
    b = maqrm(sc.game, sc.specs, seed=7, steps=100_000)
    assert a.scores == b.scores and a.policy.table == b.policy.table
    loaded = policy_from_json(a.policy.to_json(), sc.game)
    assert exact_scores(sc.game, sc.specs, loaded).scores == pytest.approx(exact_scores(sc.game, sc.specs, a.policy).scores)


def test_maqrm_without_a_vectorized_simulator_gives_the_same_kind_of_result() -> None:
    sc = games.scenario("single-lane", 1)
    # states keyed by the game's own snapshot, so the specs' predicates can read them
    adapter = DeepCopyAdapter(games.scenario("single-lane", 1).game, horizon=sc.game.horizon, key=lambda env: env.snapshot())
    result = maqrm(adapter, sc.specs, seed=0, steps=20_000, envs=8, rollouts=20)
    assert result.stats["vectorized_simulator"] is False
    assert result.samples["training"] == (20_000 // sc.game.horizon) * sc.game.horizon


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"steps": 0}, "steps"),
        ({"exploration": 1.5}, "exploration"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"discount": -1}, "discount"),
        ({"envs": 0}, "envs"),
    ],
)
def test_bad_settings_are_refused(kwargs: dict[str, object], match: str) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=match):
        maqrm(sc.game, sc.specs, **kwargs)


def test_maqrm_learns_the_obvious_policy_on_a_one_agent_reachability_task() -> None:
    from games.gridworld.env import GridworldEnv
    from marl_spec import parse_spec

    game = GridworldEnv(starts=((0, 0),), horizon=10)
    specs = {"agent_0": parse_spec("achieve at(0, (3, 3))", game.predicates)}
    result = maqrm(game, specs, seed=0, steps=1_000_000)
    ev = exact_scores(game, specs, result.policy)
    # one agent: its exact best response is the optimal value; the greedy policy reaches it
    assert ev.best_response["agent_0"] > 0.9
    assert ev.scores["agent_0"] >= ev.best_response["agent_0"] - 0.02
