"""The learned best response (marl_spec.evaluation.learned) against the exact one, on a game where
leaving the policy pays only late in a long episode and is punished for the rest of it.

Ladder: a0 climbs a ladder of N rungs (action 1 succeeds w.p. 0.9, or 0.3 while a1 pushes);
the policy has a0 climb until step T and then wait, and a1 push for good once a0 has left that
plan. a0's best response follows the plan until T and then keeps climbing under punishment. To
learn it, a0 must follow π for T steps (not wander off it at the first row of equal values) and
then try the deviation: what a Q-learning response that broke ties towards action 0 never did.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import gymnasium
import numpy as np
import pytest

from marl_spec import achieve
from marl_spec.evaluation import exact_scores, learned_scores
from marl_spec.spectrl.predicates import Atom


class Ladder:
    """State (rung,); a0's action 1 climbs one rung w.p. 0.9 (0.3 while a1 plays 1), action 0 waits."""

    possible_agents: ClassVar[list[str]] = ["a0", "a1"]
    initial_state = (0,)

    def __init__(self, rungs: int, horizon: int) -> None:
        self.rungs, self.horizon = rungs, horizon
        self.np_random = np.random.default_rng(0)
        self.state = self.initial_state
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(2)

    def transition_distribution(self, s: tuple[int], a: tuple[int, int]) -> dict[tuple[int], float]:
        if a[0] == 0 or s[0] == self.rungs:
            return {s: 1.0}
        p = 0.3 if a[1] == 1 else 0.9
        return {(s[0] + 1,): p, s: 1.0 - p}

    def sample_transition(self, s: tuple[int], a: Any) -> tuple[int]:
        dist = self.transition_distribution(s, tuple(a))
        keys = list(dist)
        return keys[int(self.np_random.choice(len(keys), p=list(dist.values())))]

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = self.initial_state
        return {a: self.state for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> Any:
        self.state = self.sample_transition(self.state, (actions["a0"], actions["a1"]))
        return {a: self.state for a in self.agents}, {}, {}, {}, {}

    def snapshot(self) -> tuple[int]:
        return self.state


class ClimbThenStop:
    """a0 climbs while t < ``stop``, then waits; a1 pushes for good once a0 has left that plan
    (the memory: whether it has)."""

    agents: ClassVar[list[str]] = ["a0", "a1"]

    def __init__(self, stop: int) -> None:
        self.stop = stop

    def _plan(self, t: int) -> int:
        return 1 if t < self.stop else 0

    def initial_memory(self) -> Hashable:
        return False

    def action_distribution(self, memory: Hashable, state: Any, t: int) -> dict[tuple[int, int], float]:
        return {(self._plan(t), 1 if memory else 0): 1.0}

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return bool(memory) or next(iter(joint_action)) != self._plan(t)

    def sample(self, memory: Hashable, state: Any, t: int, rng: np.random.Generator) -> dict[str, int]:
        (a,) = self.action_distribution(memory, state, t)
        return dict(zip(self.agents, a))


def ladder_specs(rungs: int) -> dict[str, Any]:
    return {
        "a0": achieve(Atom("top", lambda s: 1.0 if s[0] >= rungs else -1.0)),
        "a1": achieve(Atom("moved", lambda s: 1.0 if s[0] >= 1 else -1.0)),
    }


EPISODES = 1000
MC_TOL = 4 * np.sqrt(0.25 / EPISODES)  # 4 standard errors of a Bernoulli mean


@pytest.mark.parametrize("seed", [0, 3])
def test_learned_best_response_finds_a_late_punished_deviation(seed: int) -> None:
    game, policy, specs = Ladder(10, 24), ClimbThenStop(10), ladder_specs(10)
    exact = exact_scores(game, specs, policy)
    assert exact.epsilon_min > 0.6  # climbing on after T pays although a1 punishes (0.35 → 0.99)
    learned = learned_scores(Ladder(10, 24), specs, policy, episodes=EPISODES, br_steps=60_000, seed=seed)
    assert abs(learned.scores["a0"] - exact.scores["a0"]) < MC_TOL
    # a learned response is a real one: never better than the best one, up to noise
    assert learned.best_response["a0"] <= exact.best_response["a0"] + MC_TOL
    # stated tolerance of the learned ε_min at this budget: 0.1 (Q-learning error + noise)
    assert abs(learned.epsilon_min - exact.epsilon_min) < 0.1, (learned.epsilon_min, exact.epsilon_min)


def test_learned_best_response_keeps_an_optimal_policy() -> None:
    # climbing all the way is a0's best response: a learned one must not do worse than π
    game, policy, specs = Ladder(10, 12), ClimbThenStop(12), ladder_specs(10)
    exact = exact_scores(game, specs, policy)
    assert exact.epsilon_min == pytest.approx(0.0, abs=1e-12) and 0.8 < exact.scores["a0"] < 0.95
    learned = learned_scores(Ladder(10, 12), specs, policy, episodes=EPISODES, br_steps=30_000, seed=1)
    assert learned.best_response["a0"] >= learned.scores["a0"] - MC_TOL
    assert learned.epsilon_min < MC_TOL


def test_responses_share_the_rollouts_random_numbers() -> None:
    # where the response never leaves π its rollouts are π's own: the same returns, episode by episode
    game, policy, specs = Ladder(10, 12), ClimbThenStop(12), ladder_specs(10)
    learned = learned_scores(game, specs, policy, episodes=300, br_steps=2_000, seed=5)
    assert learned.best_response == learned.scores
