"""What adaptive estimation samples for (``sample_budget``): a certifying budget (the default), the
cheap verifying one, or a number of samples; and the last round's certificate is the result's."""

from __future__ import annotations

import dataclasses

import pytest

import games
from marl_spec.search import high_nash_search
from marl_spec.search.estimation.rule import AdaptiveRule


@pytest.fixture(scope="module")
def verify_run():
    sc = games.scenario("single-lane", 1)
    return sc, high_nash_search(sc.game, sc.specs, seed=0, sample_budget="verify")


def test_verify_stays_within_its_budget(verify_run) -> None:
    _, result = verify_run
    rule = AdaptiveRule()
    rounds = result.stats["adaptive_estimation"]
    assert result.config["sample_budget"] == "verify"
    assert 1 <= len(rounds) <= rule.verify_rounds + 1
    first = rounds[0]["samples"]
    # every state is found by the first BFS-ESTIMATE here, so refinement is all the rest
    assert result.stats["model_states"] * result.stats["joint_actions"] * rule.base == first
    assert result.samples["estimation"] <= rule.estimate_factor * first
    assert result.samples["enumeration"] == 0


def test_the_result_carries_the_last_rounds_certificate(verify_run) -> None:
    _, result = verify_run
    assert result.found and result.epsilon_bound is not None
    rounds = result.stats["adaptive_estimation"]
    assert result.epsilon_bound == pytest.approx(rounds[-1]["epsilon_bound"], abs=0)
    # "verify" places its samples by the verification weights: no ε̄ before the last round
    assert len(rounds) > 1 and all(r["epsilon_bound"] is None and r["per_agent"] == [] for r in rounds[:-1])


def test_a_number_caps_the_estimation_samples(verify_run) -> None:
    sc, verify = verify_run
    first = verify.stats["adaptive_estimation"][0]["samples"]
    per_pair = AdaptiveRule(rollouts=0, factored=False)  # (rollouts or pooled factors would certify it at once)
    capped = high_nash_search(sc.game, sc.specs, seed=0, sample_budget=int(1.5 * first), estimation=per_pair)
    assert first < capped.samples["estimation"] <= int(1.5 * first)
    assert capped.stats["adaptive_estimation"][0]["samples"] == first  # the same first BFS-ESTIMATE


def test_certify_is_the_default_and_samples_until_the_bound_certifies(verify_run) -> None:
    sc, verify = verify_run
    result = high_nash_search(sc.game, sc.specs, seed=0)
    assert result.config["sample_budget"] == "certify"
    assert result.config["estimation"] == dataclasses.asdict(AdaptiveRule())  # the rule is recorded whole
    assert result.verdict == "PAC-certified" and result.epsilon_bound <= 0.05
    assert all(r["epsilon_bound"] is not None for r in result.stats["adaptive_estimation"])
    # without rollouts and pooled factors the robust L_j of per-pair sets must come up to J_j: more samples
    robust = high_nash_search(sc.game, sc.specs, seed=0, estimation=AdaptiveRule(rollouts=0, factored=False))
    assert robust.verdict == "PAC-certified" and "rollouts" not in robust.certificate
    assert verify.verdict != "PAC-certified"
    assert robust.samples["estimation"] > verify.samples["estimation"] >= result.samples["estimation"]
    assert robust.epsilon_bound < verify.epsilon_bound


def test_an_estimation_rule_out_of_range_is_refused_before_any_sampling() -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match="estimation.rollout_share must be in"):
        high_nash_search(sc.game, sc.specs, seed=0, estimation=AdaptiveRule(rollout_share=1.0))
    with pytest.raises(ValueError, match="estimation.base must be an integer"):
        high_nash_search(sc.game, sc.specs, seed=0, estimation=AdaptiveRule(base=0))
    with pytest.raises(TypeError, match="estimation must be an AdaptiveRule"):
        high_nash_search(sc.game, sc.specs, seed=0, estimation=50)
    with pytest.raises(TypeError, match="estimation has no setting"):
        high_nash_search(sc.game, sc.specs, seed=0, estimation={"bsae": 50})


def test_the_rule_comes_in_as_a_record_keeps_it() -> None:
    sc = games.scenario("single-lane", 1)
    rule = AdaptiveRule(rollouts=2000)
    a = high_nash_search(sc.game, sc.specs, seed=0, estimation=rule)
    b = high_nash_search(sc.game, sc.specs, seed=0, estimation=dataclasses.asdict(rule))
    assert a.config["estimation"] == b.config["estimation"] == dataclasses.asdict(rule)
    assert (a.epsilon_bound, a.samples) == (b.epsilon_bound, b.samples)


def test_a_budget_below_the_first_estimate_says_so() -> None:
    sc = games.scenario("single-lane", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0, sample_budget=1000)
    first = result.stats["model_states"] * result.stats["joint_actions"] * AdaptiveRule().base
    assert first > 1000 and result.samples["estimation"] == first
    assert any("sample_budget=1000 is below the" in w for w in result.stats["warnings"])


@pytest.mark.parametrize("sources", ["planned", [object()], [None], 5])
def test_sources_that_are_no_candidate_sources_are_refused_before_any_sampling(sources) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(TypeError, match="sources"):
        high_nash_search(sc.game, sc.specs, seed=0, sources=sources)


def test_a_round_draws_at_most_round_growth_times_the_samples_so_far(verify_run) -> None:
    sc, _ = verify_run
    rule = AdaptiveRule(rollouts=0, factored=False, round_growth=0.5)  # (several rounds: per-pair sets, no rollouts)
    result = high_nash_search(sc.game, sc.specs, seed=0, estimation=rule)
    rounds = result.stats["adaptive_estimation"]
    assert len(rounds) >= 3
    for before, after in zip(rounds, rounds[1:]):
        assert 0 < after["samples"] - before["samples"] <= rule.round_growth * before["samples"]
        assert before["extra_samples"] == after["samples"] - before["samples"]


def test_robust_punishment_never_loosens_the_bound() -> None:
    """One round on the same M̃ and candidate: with the robust punishment τ̄ (its U_j never above the
    point τ's, ``certificate.robust_punishment``) ε̄ is at most the point punishment's, and the
    returned policy is the one certified (its τ̄ recorded in the result's config)."""
    sc = games.scenario("intersection", 1)
    bounds = {}
    for robust in (False, True):
        rule = AdaptiveRule(robust_punishment=robust, rollouts=0)
        result = high_nash_search(sc.game, sc.specs, seed=0, estimation=rule, sample_budget=1)
        assert len(result.stats["adaptive_estimation"]) == 1
        assert result.config["estimation"]["robust_punishment"] is robust
        bounds[robust] = result.epsilon_bound
    assert bounds[True] <= bounds[False] + 1e-12
