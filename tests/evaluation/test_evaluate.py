"""Evaluation: exact J_i / best responses on a hand-computed game; learned ε_min against exact."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest

import games
from marl_spec.evaluation import evaluate, exact_scores, learned_scores

from ..toy_games import SPECS, TwoBits


class GreedyFirst:
    """a0 tries until its bit is set, then waits; a1 always waits (memoryless)."""

    agents = ["a0", "a1"]

    def initial_memory(self) -> Hashable:
        return ("init",)

    def action_distribution(self, memory: Hashable, state: Any, t: int) -> dict[tuple[int, int], float]:
        return {((1 if state[0] == 0 else 0), 0): 1.0}

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return "m"

    def sample(self, memory: Hashable, state: Any, t: int, rng: np.random.Generator) -> dict[str, int]:
        (a,) = self.action_distribution(memory, state, t)
        return dict(zip(self.agents, a))




def test_exact_values_match_the_hand_computation() -> None:
    ev = exact_scores(TwoBits(), SPECS, GreedyFirst())
    # J_0 = 1 − 0.2² (two tries); J_1 = 0 (a1 never moves)
    assert ev.scores["a0"] == pytest.approx(0.96)
    assert ev.scores["a1"] == pytest.approx(0.0)
    # a0 already best-responds; a1's best response: wait at t=0 (trying collides), try at t=1
    # if a0's bit is set (0.8) and succeed (0.8): 0.64
    assert ev.best_response["a0"] == pytest.approx(0.96)
    assert ev.best_response["a1"] == pytest.approx(0.64)
    assert ev.epsilon_min == pytest.approx(0.64)
    assert ev.method == "exact" and ev.welfare == pytest.approx(0.48)


def test_evaluate_picks_exact_when_there_is_a_model_and_learned_on_request() -> None:
    assert evaluate(TwoBits(), SPECS, GreedyFirst()).method == "exact"
    ev = evaluate(TwoBits(), SPECS, GreedyFirst(), exact=False, episodes=2000, br_steps=4000, seed=1)
    assert ev.method == "learned" and ev.samples > 0
    # Monte-Carlo tolerance: 4 standard errors of a Bernoulli mean over 2000 episodes
    tol = 4 * np.sqrt(0.25 / 2000)
    assert abs(ev.scores["a0"] - 0.96) < tol and ev.scores["a1"] == 0.0
    assert abs(ev.best_response["a1"] - 0.64) < tol
    assert abs(ev.epsilon_min - 0.64) < tol


def test_learned_epsilon_min_converges_to_exact_on_single_lane() -> None:
    from marl_spec.baselines.common import TimedPolicy
    from marl_spec.spectrl.reward_machine import reward_machine

    sc = games.scenario("single-lane", 4)
    agents = list(sc.game.possible_agents)
    # everyone always plays action 1: real but fractional gains (agents 0 and 1 gain 0.85)
    policy = TimedPolicy(agents, [reward_machine(sc.specs[a]) for a in agents], {}, (1, 1, 1), timed=False)
    exact = exact_scores(sc.game, sc.specs, policy)
    assert 0.5 < exact.epsilon_min < 0.95  # the check below is not vacuous
    learned = learned_scores(sc.game, sc.specs, policy, episodes=2000, br_steps=100_000, seed=0)
    tol = 4 * np.sqrt(0.25 / 2000)
    for agent in exact.scores:
        assert abs(learned.scores[agent] - exact.scores[agent]) < tol
        # a learned best response is (up to MC noise) never better than the exact one
        assert learned.best_response[agent] <= exact.best_response[agent] + tol
    # stated tolerance for the learned ε_min: 0.05 (Q-learning error + MC noise)
    assert abs(learned.epsilon_min - exact.epsilon_min) < 0.05, (learned.epsilon_min, exact.epsilon_min)


def test_learned_evaluation_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="episodes"):
        learned_scores(TwoBits(), SPECS, GreedyFirst(), episodes=0)
