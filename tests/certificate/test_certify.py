"""The certificate by hand, its failure budget, and its place in search results."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest

import games
from marl_spec import achieve, high_nash_search
from marl_spec.certificate.certify import Certificate, certify, verdict_of
from marl_spec.certificate.confidence import CertificateUnavailable, clopper_pearson, confidence_sets, label_failure
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.search import SearchResult
from marl_spec.spectrl.predicates import Atom
from marl_spec.spectrl.reward_machine import reward_machine


class OneStep:
    """State 0 → goal state 1 for sure under joint action (0, 0); under (1, 0) w.p. 1/2. H = 1;
    agent a1 has a single action."""

    possible_agents = ["a0", "a1"]
    horizon = 1

    def __init__(self) -> None:
        self.np_random = np.random.default_rng(0)
        self.state = 0
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(2 if agent == "a0" else 1)

    def transition_distribution(self, s: int, a: tuple[int, int]) -> dict[int, float]:
        if s == 1:
            return {1: 1.0}
        return {1: 1.0} if a[0] == 0 else {1: 0.5, 0: 0.5}

    def sample_transitions(self, s: int, a: tuple[int, int], n: int) -> dict[int, int]:
        dist = self.transition_distribution(s, a)
        counts = self.np_random.multinomial(n, list(dist.values()))
        return {k: int(c) for k, c in zip(dist, counts) if c}

    def reset(self, seed: int | None = None, options: Any = None) -> Any:
        self.state = 0
        return {a: 0 for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> Any:
        raise AssertionError("only sample_transitions is used")

    def snapshot(self) -> int:
        return self.state

    def restore(self, state: int) -> None:
        self.state = state


class Stay:
    """Always the joint action (0, 0), no memory."""

    agents = ["a0", "a1"]
    memory_ignores_time = True

    def initial_memory(self) -> Any:
        return 0

    def action_distribution(self, memory: Any, state: Any, t: int) -> dict[tuple[int, int], float]:
        return {(0, 0): 1.0}

    def next_memory(self, memory: Any, state: Any, joint_action: Any, next_state: Any, t: int) -> Any:
        return 0


def test_one_step_bound_by_hand() -> None:
    """Under (0, 0) all n_h held-out draws land in the goal: its Clopper-Pearson lower bound is
    α^(1/n_h), so L = α^(1/n_h); the optimistic value of playing (0, 0) is 1. With the epoch split
    alone, label 1 has δ₁ = p/2, half of it for the box: α = δ₁ / 1 level / 2 / (2 sides · 2 cells)
    = p / 16, hence ε̄ = 1 − (p/16)^(1/n_h) for both agents (the L1 ball, radius
    sqrt(2 (ln 2 + ln(4/p)) / n_h), is looser on a deterministic pair)."""
    game = OneStep()
    goal = Atom("goal", lambda s: 1.0 if s == 1 else -1.0)
    machines = [reward_machine(achieve(goal))] * 2
    k, split, p = 400, 40, 0.05
    model = bfs_estimate(Sampler(game, rng=np.random.default_rng(1)), samples_per_pair=k, horizon=1, split=split)
    cert = certify(model, Stay(), machines, p=p)
    n_h = k - split
    expected = 1 - (p / 16) ** (1 / n_h)
    assert cert.epsilon_bound == pytest.approx(expected, rel=1e-9)
    for agent in ("a0", "a1"):
        assert cert.agents[agent]["J_lower"] == pytest.approx((p / 16) ** (1 / n_h), rel=1e-9)
        assert cert.agents[agent]["deviation_upper"] == pytest.approx(1.0)
    assert cert.heldout_samples == model.num_states * model.num_joint_actions * n_h


def test_failure_budget_adds_up_to_at_most_p() -> None:
    """(★) by the union bound: Σ over pairs, levels, cells and sides of α ≤ p (dropping the split
    over pairs or cells breaks this)."""
    for max_pairs in (None, 50, 10**6):
        k = np.arange(1, 2**18)
        assert label_failure(k, 0.05, max_pairs).sum() <= 0.05 * (1 + 1e-12)
    sc = games.scenario("single-lane", 1)
    model = bfs_estimate(Sampler(sc.game, rng=np.random.default_rng(0)), samples_per_pair=40, horizon=sc.game.horizon,
                         split=4, levels=(40, 160, 640))
    sets = confidence_sets(model, 0.05, max_pairs=10**5 * model.num_joint_actions)
    cells = np.diff(sets.ptr) + 1
    assert sets.alpha is not None
    assert float((sets.alpha * 2 * cells * len(model.levels)).sum()) <= 0.05


def test_clopper_pearson_is_the_exact_binomial_interval() -> None:
    """The Beta quantiles (Clopper & Pearson 1934), against scipy.stats, and the binomial tails they
    bound: Pr[X ≥ c | P = lower] = α = Pr[X ≤ c | P = upper]; 0 and 1 at the edges."""
    from scipy import stats

    gen = np.random.default_rng(0)
    n = gen.integers(1, 5000, 2000)
    c = gen.integers(0, n + 1)
    c[:5], c[5:10] = 0, n[5:10]
    alpha = 10.0 ** gen.uniform(-14, -1, 2000)
    lower, upper = clopper_pearson(c, n, alpha)
    lo, hi = c > 0, c < n
    np.testing.assert_allclose(lower[lo], stats.beta.ppf(alpha[lo], c[lo], n[lo] - c[lo] + 1), rtol=1e-12, atol=0)
    np.testing.assert_allclose(upper[hi], stats.beta.isf(alpha[hi], c[hi] + 1, n[hi] - c[hi]), rtol=1e-12, atol=0)
    assert (lower[~lo] == 0).all() and (upper[~hi] == 1).all()
    np.testing.assert_allclose(
        stats.binom.sf(c[lo] - 1, n[lo], lower[lo]), alpha[lo], rtol=1e-2
    )  # the tails in floating point
    np.testing.assert_allclose(stats.binom.cdf(c[hi], n[hi], upper[hi]), alpha[hi], rtol=1e-2)


def test_no_heldout_draws_no_certificate() -> None:
    sc = games.scenario("single-lane", 1)
    model = bfs_estimate(Sampler(sc.game, rng=np.random.default_rng(0)), samples_per_pair=20, horizon=sc.game.horizon)
    with pytest.raises(CertificateUnavailable, match="held-out"):
        confidence_sets(model, 0.05)


def test_verdicts() -> None:
    assert verdict_of(None, 0.05, accepted=False) == "no equilibrium found"
    assert verdict_of(None, 0.05, accepted=True).startswith("not certified: no ε̄ computed")
    loose = Certificate(epsilon_bound=0.3, agents={}, method="", p=0.05, samples=10, heldout_samples=9, pairs=1)
    assert verdict_of(loose, 0.05, accepted=True, samples_needed=2_500_000) == (
        "not certified: ε̄ = 0.3 > ε = 0.05; passes verification on the estimated model only; "
        "the bound projects about 2.5M estimation samples to certify"
    )
    assert verdict_of(loose, 0.3, accepted=True) == "PAC-certified"
    assert verdict_of(loose, 0.05, accepted=False) == "no equilibrium found"


def test_search_reports_the_certificate_and_it_round_trips() -> None:
    sc = games.scenario("single-lane", 1)
    result = high_nash_search(
        sc.game, sc.specs, seed=0, candidates="paths", samples_per_pair=400, edge_steps=4000, rollouts=200
    )
    assert result.certificate is not None and 0.0 <= result.epsilon_bound <= 1.0
    assert set(result.certificate["agents"]) == set(sc.specs)
    back = SearchResult.from_json(result.to_json(include_policy=False))
    assert back.epsilon_bound == result.epsilon_bound and back.certificate == result.certificate
    off = high_nash_search(
        sc.game,
        sc.specs,
        seed=0,
        candidates="paths",
        samples_per_pair=400,
        edge_steps=4000,
        rollouts=200,
        certify=False,
    )
    assert off.epsilon_bound is None and off.verdict.startswith("not certified: no ε̄ computed (certify=False)")
