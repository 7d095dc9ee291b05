"""EstimatePolicyWelfare in lockstep (``WelfareRollouts``): unbiased against the exact J_i of the
same path policy, every simulator step counted, the same numbers for the same seed, and the
sequential rollout's numbers when the game is deterministic."""

from __future__ import annotations

import math

import numpy as np
import pytest

import games
from marl_spec.evaluation import exact_scores
from marl_spec.graph.abstract import abstract_graph
from marl_spec.learning.config import QLearningConfig
from marl_spec.markov.episode import deterministic_actor, play_episode
from marl_spec.markov.sampler import Sampler
from marl_spec.search.prioritized_enumeration import WelfareRollouts, estimate_welfare, prioritized_enumeration
from marl_spec.spectrl.reward_machine import JointLabeller, reward_machine

CONFIG = QLearningConfig(edge_steps=3000, rollouts=100)


def _candidates(sc: games.Scenario, seed: int) -> tuple[Sampler, dict, list]:  # type: ignore[type-arg]
    sampler = Sampler(sc.game, rng=np.random.default_rng(seed))
    rms = {a: reward_machine(s) for a, s in sc.specs.items()}
    graphs = {a: abstract_graph(s) for a, s in sc.specs.items()}
    found = prioritized_enumeration(
        sampler, graphs, rms, horizon=sc.game.horizon, config=CONFIG, welfare_rollouts=50, default_action=0,
        rng=sampler.rng,
    )
    return sampler, rms, found


@pytest.mark.parametrize(("name", "k"), [("intersection", 1), ("single-lane", 3)])
def test_estimates_are_within_monte_carlo_error_of_the_exact_values(name: str, k: int) -> None:
    sc = games.scenario(name, k)
    sampler, rms, found = _candidates(sc, seed=1)
    rollouts = 4000
    for cand in found[:4]:
        truth = exact_scores(sc.game, sc.specs, cand.policy).scores
        before = sampler.steps
        estimate = estimate_welfare(sampler, cand.policy, rms, horizon=sc.game.horizon, rollouts=rollouts)
        assert sampler.steps - before == rollouts * sc.game.horizon  # every step counted, none skipped
        for agent, value in estimate.items():
            sd = math.sqrt(max(truth[agent] * (1 - truth[agent]), 1e-4) / rollouts)
            assert abs(value - truth[agent]) <= 5 * sd, (cand.label(), agent, value, truth[agent])


def test_the_same_seed_gives_the_same_estimates() -> None:
    runs = []
    for _ in range(2):
        _, _, found = _candidates(games.scenario("intersection", 1), seed=4)
        runs.append([(c.welfare, c.scores, c.label()) for c in found])
    assert runs[0] == runs[1]
    assert len({w for w, _, _ in runs[0]}) > 1  # (estimates that differ among the candidates)


def test_a_deterministic_game_gives_the_sequential_rollouts_numbers() -> None:
    sc = games.scenario("single-lane", 3, fail_prob=0.0)
    sampler, rms, found = _candidates(sc, seed=2)
    labeller = JointLabeller(list(rms.values()))
    lockstep = WelfareRollouts(sampler, labeller, horizon=sc.game.horizon, rollouts=7)
    for cand in found[:5]:
        act, next_memory = deterministic_actor(cand.policy, sampler.joint_actions)
        qs = [tuple(rm.initial for rm in rms.values())]
        play_episode(sampler.reset(), cand.policy.initial_memory(), sc.game.horizon, act=act, step=sampler.sample,
                     next_memory=next_memory, read=lambda t, s, m: qs.append(labeller.advance(qs[-1], s)))
        sequential = [float(rm.is_accepting(q)) for rm, q in zip(rms.values(), qs[-1])]
        assert lockstep(cand.policy) == sequential
