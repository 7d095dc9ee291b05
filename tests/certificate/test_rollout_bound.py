"""Rollout bounds on J_j (``certificate.rollout_bound``): below the exact J_j, close to it, every
step counted; and how a certificate takes them (``raise_lower``, ``with_rollout_bound``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import games
from marl_spec import high_nash_search
from marl_spec.certificate.certify import Certificate, raise_lower, with_rollout_bound
from marl_spec.certificate.robust_dp import AgentBounds
from marl_spec.certificate.rollout_bound import RolloutBound, rollout_bound
from marl_spec.evaluation import exact_scores
from marl_spec.markov.sampler import Sampler
from marl_spec.spectrl.reward_machine import reward_machine

from .random_games import RandomPolicy, RareShortcutRace, TableGame


def _bound(game, policy, rollouts: int, alpha: float, seed: int, specs=None) -> tuple[RolloutBound, Sampler]:
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    machines = [reward_machine(s) for s in (specs or game.specs()).values()]
    before = sampler.steps
    bound = rollout_bound(sampler, policy, machines, horizon=game.horizon, rollouts=rollouts, alpha=alpha,
                          rng=np.random.default_rng(seed + 1))
    assert bound.samples == sampler.steps - before <= rollouts * game.horizon
    return bound, sampler


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), mixed=st.booleans(), rare=st.sampled_from([0.0, 0.03]))
def test_the_rollout_bound_lies_below_the_exact_value_and_near_it(seed: int, mixed: bool, rare: float) -> None:
    game = TableGame(seed, states=5, branching=3, horizon=3, rare=rare)
    policy = RandomPolicy(seed, mixed=mixed)
    exact = list(exact_scores(game, game.specs(), policy).scores.values())
    bound, _ = _bound(game, policy, 2000, 1e-4, seed)
    assert bound.rollouts == 2000 and len(bound.lower) == 2
    for low, j, c in zip(bound.lower, exact, bound.successes):
        assert low <= j + 1e-12  # Pr[L^roll > J] ≤ α = 1e-4 per agent
        assert low >= j - 0.12  # and not vacuous: a Clopper-Pearson width at N = 2000
        assert 0 <= c <= 2000


def test_rollouts_stop_once_every_outcome_is_decided() -> None:
    game = RareShortcutRace(length=1, horizon=8, rare=0.05, move=1.0)
    first = game.specs()["a0"]
    specs = {"a0": first, "a1": first}  # both want agent 0 first: accepted, for both, once it arrives

    class ZeroMoves:
        agents = ["a0", "a1"]

        def initial_memory(self):
            return 0

        def action_distribution(self, memory, state, t):
            return {(1, 0): 1.0}

        def next_memory(self, memory, state, joint_action, next_state, t):
            return 0

    bound, _ = _bound(game, ZeroMoves(), 500, 0.01, 0, specs)
    # agent 0 arrives at step 1 with certainty: both machines accept then, and no later step is drawn
    assert bound.successes == (500, 500) and bound.samples == 500
    assert bound.lower[0] == pytest.approx(0.01 ** (1 / 500))  # the one-sided Clopper-Pearson bound at c = N


def test_raise_lower_keeps_the_deviation_bound_and_its_weights() -> None:
    w_all, w_dev = np.array([0.3, 0.2]), np.array([0.0, 0.2])
    bounds = [AgentBounds(0.5, 0.9, w_all, w_dev), AgentBounds(0.8, 0.85, w_all, w_dev)]
    out = raise_lower(bounds, [0.7, 0.6])
    assert out[0].on_policy == 0.7 and out[0].deviation == 0.9 and out[0].pair_weight is w_dev
    assert out[1].on_policy == 0.8 and out[1].pair_weight is w_all  # the robust L is the larger: all weights
    cert = Certificate(0.4, {"a": {"J_lower": 0.5}, "b": {"J_lower": 0.8}}, "m", 0.05, 10, 9, 2, bounds)
    both = with_rollout_bound(cert, RolloutBound((0.7, 0.6), (7, 6), 10, 30, 0.01))
    assert both.epsilon_bound == pytest.approx(0.2) and both.agents["a"]["J_lower_robust"] == 0.5
    assert both.agents["a"]["J_lower_rollouts"] == 0.7 and both.rollouts == 10 and both.rollout_samples == 30
    assert both.to_json()["rollouts"] == 10


def test_a_certifying_search_bounds_J_by_rollouts_and_counts_them() -> None:
    sc = games.scenario("single-lane", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0)
    cert = result.certificate
    assert result.verdict == "PAC-certified" and cert is not None
    rolled = [a for a in cert["agents"].values() if "J_lower_rollouts" in a]
    if cert.get("rollouts"):  # drawn where the robust bound alone did not certify
        assert rolled and all(a["J_lower"] >= a["J_lower_rollouts"] for a in rolled)
        assert result.samples["evaluation"] >= cert["rollout_samples"] > 0
    exact = exact_scores(sc.game, sc.specs, result.policy)
    assert exact.epsilon_min <= result.epsilon_bound
    for name, part in cert["agents"].items():
        assert part["J_lower"] <= exact.scores[name] + 1e-9


def _batches(rollout_cost: float, seed: int = 3):
    """RolloutBounds on a random game, a policy, its exact J and a vacuous-L certificate whose U_j sits
    0.01 above J_j: what a batch of N rollouts is expected to give decides whether ε = ``epsilon(N)`` is met."""
    from marl_spec.search.estimation import AdaptiveRule
    from marl_spec.search.estimation.rollouts import RolloutBounds

    game = TableGame(seed, states=5, branching=3, horizon=3)
    policy = RandomPolicy(seed, mixed=True)
    exact = list(exact_scores(game, game.specs(), policy).scores.values())
    machines = [reward_machine(s) for s in game.specs().values()]
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    rule = AdaptiveRule(rollouts=100, rollout_cost=rollout_cost)
    rolls = RolloutBounds(rule, 0.05, machines, game.horizon, sampler)
    bounds = [AgentBounds(0.0, j + 0.01, np.zeros(1), np.zeros(1)) for j in exact]
    cert = Certificate(max(b.gain for b in bounds), {"a0": {"J_lower": 0.0}, "a1": {"J_lower": 0.0}}, "m", 0.05, 10, 9,
                       1, bounds)

    def epsilon(n: int) -> float:
        return max(b.gain for b in raise_lower(bounds, rolls.expected(exact, n)))

    return rolls, sampler, policy, exact, cert, epsilon


def test_a_rollout_batch_grows_by_fours_where_the_smaller_would_not_certify_and_it_is_affordable() -> None:
    rolls, sampler, policy, exact, cert, epsilon = _batches(rollout_cost=1.0)
    candidate = object()
    eps = 0.5 * (epsilon(400) + epsilon(1600))  # 400 episodes are not expected to certify, 1,600 are
    assert rolls.affordable(400 * 3) == 400 and rolls.affordable(1600 * 3) == 1600  # before a batch: H = 3 steps each
    out = rolls.raise_lower(cert, candidate, policy, exact, eps, 400 * 3)
    assert out is cert and sampler.steps == 0  # 1,600 are not affordable yet: nothing drawn
    out = rolls.raise_lower(cert, candidate, policy, exact, eps, 1600 * 3)
    bound = rolls.bound_of(candidate)
    assert bound is not None and bound.rollouts == 1600 and sampler.steps == bound.samples > 0
    assert all(low <= j + 1e-12 for low, j in zip(bound.lower, exact))
    assert out.rollouts == 1600
    assert out.epsilon_bound == pytest.approx(max(b.gain for b in raise_lower(cert.bounds, bound.lower)))
    # a later round, with more samples drawn, may give the same candidate a larger batch; its latest bounds it
    later = 0.5 * (epsilon(1600) + epsilon(6400))
    steps = sampler.steps
    again = rolls.raise_lower(cert, candidate, policy, exact, later, 10**7)
    if out.epsilon_bound <= later:  # the batch drawn already certifies there
        assert again.rollouts == 1600 and sampler.steps == steps
    else:
        assert rolls.bound_of(candidate).rollouts == 6400 and again.rollouts == 6400 and sampler.steps > steps


def test_without_rollout_cost_a_candidate_gets_one_batch_of_the_smallest_size() -> None:
    rolls, sampler, policy, exact, cert, epsilon = _batches(rollout_cost=0.0)
    candidate = object()
    assert rolls.affordable(10**9) == 100
    # 100 episodes are not expected to certify: nothing is drawn
    assert rolls.raise_lower(cert, candidate, policy, exact, epsilon(100) - 1e-6, 10**9) is cert
    assert sampler.steps == 0
    rolls.raise_lower(cert, candidate, policy, exact, epsilon(100) + 1e-6, 10**9)
    steps = sampler.steps
    assert rolls.bound_of(candidate).rollouts == 100 and steps > 0
    rolls.raise_lower(cert, candidate, policy, exact, 0.0, 10**9)  # never certifies: still no second batch
    assert sampler.steps == steps and len(rolls.drawn) == 1
    assert rolls.floors(candidate, exact, 10**9) == list(rolls.bound_of(candidate).lower)
