"""Sampling a game from its ``transition_distribution``: same distribution, same accounting.

A game with the true model and no ``FastSampler`` method is sampled from the cached
distribution of each (state, joint action) instead of ``restore`` + ``step``; these tests check
that the draws follow the simulator's distribution, that every draw is counted as a step, that
the path is taken exactly for such games, and that a broken model is named.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import gymnasium
import numpy as np
import pytest
from scipy.stats import chi2_contingency, chisquare

import games
from marl_spec import GameModelError
from marl_spec.markov import Sampler, bfs_estimate
from marl_spec.markov.protocols import samples_from_model

from ..toy_games import ResetToInitial

SHIFTS = {0: {0: 0.5, 1: 0.3, 2: 0.2}, 1: {1: 0.97, 3: 0.03}}
"""Action → {shift: probability}: from state s the next state is (s + shift) mod 4."""


class Ring(ResetToInitial):
    """One agent on a ring of 4 states; only the model and ``step`` (no fast sampler).

    ``steps_taken`` counts calls of ``step``, so a test can tell which path the sampler took.
    """

    possible_agents = ["a"]
    horizon = 6
    predicates: dict[str, Any] = {}
    initial_state = 0

    def __init__(self) -> None:
        self.agents = list(self.possible_agents)
        self.np_random = np.random.default_rng()
        self.state = self.initial_state
        self.steps_taken = 0

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(2)

    def transition_distribution(self, state: int, joint_action: Any) -> dict[int, float]:
        shifts = SHIFTS[int(joint_action[0])]
        return {(state + d) % 4: p for d, p in shifts.items()}

    def snapshot(self) -> int:
        return self.state

    def restore(self, state: int) -> dict[str, int]:
        self.state, self.agents = int(state), list(self.possible_agents)
        return {a: self.state for a in self.agents}

    def step(self, actions: dict[str, int]) -> tuple[dict[str, Any], ...]:
        self.steps_taken += 1
        dist = self.transition_distribution(self.state, (actions["a"],))
        outcomes = list(dist)
        self.state = outcomes[self.np_random.choice(len(outcomes), p=list(dist.values()))]
        nothing = {a: 0 for a in self.agents}
        return {a: self.state for a in self.agents}, nothing, nothing, nothing, {a: {} for a in self.agents}


class StepOnly:
    """``game`` without its model: the sampler has to restore and step."""

    def __init__(self, game: object) -> None:
        self.inner = game

    def __getattr__(self, name: str) -> object:
        if name == "transition_distribution":
            raise AttributeError(name)
        return getattr(self.inner, name)


class Spy:
    """``game`` with its calls of ``name`` counted in ``calls``."""

    def __init__(self, game: object, name: str) -> None:
        self.inner, self.name, self.calls = game, name, 0

    def __getattr__(self, name: str) -> object:
        value = getattr(self.inner, name)
        if name != self.name:
            return value

        def counted(*args: Any) -> Any:
            self.calls += 1
            return value(*args)

        return counted


def model_counts(state: int, action: int, n: int) -> np.ndarray:
    """The expected counts of the next states 0..3 in ``n`` draws."""
    out = np.zeros(4)
    for succ, p in Ring().transition_distribution(state, (action,)).items():
        out[succ] += n * p
    return out


def as_row(counts: dict[int, int]) -> np.ndarray:
    row = np.zeros(4)
    for succ, c in counts.items():
        row[succ] += c
    return row


def test_a_model_only_game_is_sampled_from_its_model_and_never_stepped() -> None:
    game = Ring()
    sampler = Sampler(game, rng=np.random.default_rng(0))
    assert samples_from_model(game) and sampler.from_model
    s0 = sampler.reset()
    sampler.sample(s0, (0,))
    sampler.sample_counts(s0, (1,), 500)
    sampler.sample_batch(np.zeros(50, dtype=np.int64), np.ones(50, dtype=np.int64))
    assert game.steps_taken == 0
    assert sampler.steps == 1 + 500 + 50


def test_games_with_their_own_sampler_keep_it() -> None:
    batch = Spy(games.scenario("single-lane", 1).game, "sample_transitions")
    sampler = Sampler(batch, rng=np.random.default_rng(0))
    assert not samples_from_model(batch) and not sampler.from_model
    sampler.sample_counts(sampler.initial_state, (0, 0, 0), 200)
    assert batch.calls == 1 and sampler.steps == 200
    stepped = StepOnly(Ring())
    assert not samples_from_model(stepped) and not Sampler(stepped, rng=np.random.default_rng(0)).from_model


def test_the_draws_follow_the_model_and_the_simulator() -> None:
    n = 20_000
    sampler = Sampler(Ring(), rng=np.random.default_rng(1))
    slow = Sampler(StepOnly(Ring()), rng=np.random.default_rng(1))
    for state, action in ((0, 0), (2, 1)):
        drawn = as_row(sampler.sample_counts(state, (action,), n))
        expected = model_counts(state, action, n)
        support = expected > 0
        assert not drawn[~support].any()
        assert chisquare(drawn[support], expected[support]).pvalue > 1e-3
        stepped = as_row(slow.sample_counts(state, (action,), n))
        assert chi2_contingency(np.stack([drawn[support], stepped[support]])).pvalue > 1e-3
    sid = sampler.index(3)
    batch = sampler.sample_batch(np.full(n, sid, dtype=np.int64), np.zeros(n, dtype=np.int64))
    drawn = as_row(Counter(sampler.state_of(int(k)) for k in batch))
    expected = model_counts(3, 0, n)
    assert chisquare(drawn[expected > 0], expected[expected > 0]).pvalue > 1e-3
    singles = as_row(Counter(sampler.sample(1, (0,)) for _ in range(2000)))
    expected = model_counts(1, 0, 2000)
    assert chisquare(singles[expected > 0], expected[expected > 0]).pvalue > 1e-3


def test_every_draw_is_counted_by_phase_as_a_step_would_be() -> None:
    fast = Sampler(Ring(), rng=np.random.default_rng(0))
    slow = Sampler(StepOnly(Ring()), rng=np.random.default_rng(0))
    for sampler in (fast, slow):
        s = sampler.reset()
        with sampler.phase("a"):
            for _ in range(7):
                s = sampler.sample(s, (1,))
        with sampler.phase("b"):
            assert sum(sampler.sample_counts(s, (0,), 100).values()) == 100
        with sampler.phase("c"):
            sampler.sample_batch(np.array([sampler.index(s)] * 30), np.zeros(30, dtype=np.int64))
    assert fast.by_phase == slow.by_phase == {"a": 7, "b": 100, "c": 30}
    assert fast.counts("a", "b", "c") == slow.counts("a", "b", "c")


def test_bfs_estimate_on_the_model_counts_all_k_draws_per_pair() -> None:
    sampler = Sampler(Ring(), rng=np.random.default_rng(2))
    model = bfs_estimate(sampler, samples_per_pair=400, horizon=Ring.horizon)
    assert model.num_states == 4
    assert model.num_samples == 4 * 2 * 400 == sampler.steps
    est = model.probabilities(0, (1,))
    assert set(est) <= {1, 3} and abs(est[1] - 0.97) < 0.05


def test_the_same_seed_gives_the_same_draws() -> None:
    def draws(seed: int) -> list[Any]:
        sampler = Sampler(Ring(), rng=np.random.default_rng(seed))
        ids = sampler.sample_batch(np.full(20, sampler.index(0)), np.zeros(20, dtype=np.int64))
        return [sampler.sample_counts(0, (0,), 300), ids.tolist(), sampler.sample(0, (1,))]

    assert draws(5) == draws(5)
    assert draws(5) != draws(6)


class Leaky(Ring):
    """A broken model: its probabilities sum to 0.9."""

    def transition_distribution(self, state: int, joint_action: Any) -> dict[int, float]:
        return {state: 0.9}


class Negative(Ring):
    """A broken model: a negative probability."""

    def transition_distribution(self, state: int, joint_action: Any) -> dict[int, float]:
        return {state: 1.5, (state + 1) % 4: -0.5}


@pytest.mark.parametrize(("game", "message"), [(Leaky(), "sum to 0.9"), (Negative(), "finite number >= 0")])
def test_a_broken_model_is_named(game: Ring, message: str) -> None:
    sampler = Sampler(game, rng=np.random.default_rng(0))
    with pytest.raises(GameModelError, match=message):
        sampler.sample_counts(0, (0,), 10)
