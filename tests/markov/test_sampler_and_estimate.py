"""The counting sampler, BFS-ESTIMATE (Alg. 5), the PAC sample size, and the deep-copy adapter."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import games
from marl_spec import GameCapabilityError, StateBudgetExceeded
from marl_spec.markov import DeepCopyAdapter, Sampler, bfs_estimate, certified_delta, pac_samples_per_pair


def test_sampler_counts_every_step_by_phase() -> None:
    game = games.make("single-lane")
    sampler = Sampler(game, rng=np.random.default_rng(0))
    s = sampler.reset()
    with sampler.phase("a"):
        for _ in range(7):
            s = sampler.sample(s, (1, 1, 1))
    with sampler.phase("b"):
        sampler.sample_counts(s, (0, 0, 0), 100)
    assert sampler.steps == 107
    assert sampler.by_phase == {"a": 7, "b": 100}


def test_bfs_estimate_discovers_all_reachable_states_and_counts_samples() -> None:
    sc = games.scenario("intersection", 1)
    sampler = Sampler(sc.game, rng=np.random.default_rng(1))
    model = bfs_estimate(sampler, samples_per_pair=300, horizon=sc.game.horizon)
    assert model.num_states == 48  # §6.7.1
    assert model.num_samples == 48 * 8 * 300 == sampler.steps
    # estimated probabilities are close to the true ones
    for state in model.states[:10]:
        for a in model.joint_actions:
            est = model.probabilities(state, a)
            true = sc.game.transition_distribution(state, a)
            assert set(est) <= set(true)
            assert max(abs(est.get(s, 0.0) - p) for s, p in true.items()) < 0.1
    assert model.matrix.shape == (48 * 8, 48)
    assert np.allclose(model.matrix.sum(axis=1), 1.0)


def test_bfs_estimate_state_budget() -> None:
    sampler = Sampler(games.make("gridworld"), rng=np.random.default_rng(0))
    with pytest.raises(StateBudgetExceeded, match="max_states=10"):
        bfs_estimate(sampler, samples_per_pair=50, horizon=20, max_states=10)


def test_pac_samples_and_certified_delta_invert_each_other() -> None:
    kw = dict(p=0.05, num_states=48, memory_states=4, rm_states=3, horizon=20, joint_actions=8)
    k = pac_samples_per_pair(delta=0.01, **kw)
    assert k > 10**12  # Alg. 5, line 2 is astronomically conservative
    assert certified_delta(samples_per_pair=k, **kw) <= 0.01
    assert certified_delta(samples_per_pair=2000, **kw) > 1.0


class _NoRestore:
    possible_agents = ["a"]

    def reset(self, seed=None, options=None):  # noqa: ANN001, ANN201
        return {}, {}

    def step(self, actions):  # noqa: ANN001, ANN201
        return {}, {}, {}, {}, {}

    def action_space(self, agent):  # noqa: ANN001, ANN201
        import gymnasium

        return gymnasium.spaces.Discrete(2)

    def snapshot(self):  # noqa: ANN201
        return 0


def test_missing_restore_is_named() -> None:
    with pytest.raises(GameCapabilityError, match=r"restore\(state\) \(Assumption 6.1"):
        Sampler(_NoRestore(), rng=np.random.default_rng(0))


def test_deep_copy_adapter_makes_any_parallel_env_restorable() -> None:
    inner = games.make("single-lane")
    adapter = DeepCopyAdapter(inner, horizon=20, key=lambda env: env.snapshot())
    adapter.reset(seed=3)
    s0 = adapter.snapshot()
    adapter.step({a: 1 for a in adapter.possible_agents})
    s1 = adapter.snapshot()
    adapter.restore(s0)
    assert adapter.snapshot() == s0
    adapter.restore(s1)
    assert adapter.snapshot() == s1
    with pytest.raises(GameCapabilityError, match="observed"):
        adapter.restore((9, 9, 9))
    sampler = Sampler(adapter, rng=np.random.default_rng(0))
    assert sampler.sample(s0, (0, 0, 0)) == s0


def test_deep_copy_adapter_draws_one_random_stream_across_restores() -> None:
    # the env keeps its generator in a plain np_random attribute, as PettingZoo's environments do
    inner = games.make("intersection", horizon=10**6)
    adapter = DeepCopyAdapter(inner, horizon=20, key=lambda env: env.snapshot())
    adapter.reset(seed=3)
    s0 = adapter.snapshot()
    joint = {a: 1 for a in adapter.possible_agents}
    draws = Counter()
    for _ in range(400):
        adapter.restore(s0)
        adapter.step(joint)
        draws[adapter.snapshot()] += 1
    model = inner.transition_distribution(s0, tuple(joint.values()))
    likely = max(model, key=model.get)
    assert len(draws) > 1, "every restore replayed the first visit's draws"
    assert set(draws) <= set(model) and abs(draws[likely] / 400 - model[likely]) < 0.06


class _Frozen:
    """An env whose ``np_random`` is a property without a setter."""

    def __init__(self) -> None:
        self.possible_agents = ["a"]
        self.agents = ["a"]

    @property
    def np_random(self) -> np.random.Generator:
        return np.random.default_rng(0)

    def step(self, actions: dict) -> None:
        pass


def test_deep_copy_adapter_refuses_a_generator_it_cannot_continue() -> None:
    adapter = DeepCopyAdapter(_Frozen(), horizon=2, key=lambda env: 0)
    adapter.snapshot()
    with pytest.raises(GameCapabilityError, match="np_random cannot be set"):
        adapter.restore(0)


class _OnlyStep:
    """A game with neither fast sampler nor model: every draw is restore + step."""

    def __init__(self, game: object) -> None:
        self._game = game

    def __getattr__(self, name: str) -> object:
        if name in ("sample_transition", "sample_transitions", "transition_distribution"):
            raise AttributeError(name)
        return getattr(self._game, name)


def test_declared_fast_samplers_are_used_and_counted_like_steps() -> None:
    from marl_spec.markov.protocols import FastSampler, declared_initial_state, fast_sampler

    sc = games.scenario("single-lane", 1)
    game = sc.game
    assert isinstance(game, FastSampler)
    assert declared_initial_state(game) is not None
    with pytest.raises(ValueError, match="not a FastSampler method"):
        fast_sampler(game, "sample")
    slow = _OnlyStep(game)
    assert fast_sampler(slow, "sample_transitions") is None
    fast_s, slow_s = Sampler(game, rng=np.random.default_rng(0)), Sampler(slow, rng=np.random.default_rng(0))
    s0, a = fast_s.initial_state, (0,) * len(game.possible_agents)
    for sampler in (fast_s, slow_s):
        counts = sampler.sample_counts(s0, a, 50)
        assert sum(counts.values()) == 50 and sampler.steps == 50
        assert set(counts) <= set(game.transition_distribution(s0, a))
