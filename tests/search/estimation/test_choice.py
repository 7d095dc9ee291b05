"""The estimation stage: the estimator a SearchConfig names, behind one protocol, and what a fixed K
hands on (``search.estimation.choice``, ``.stage``, ``.fixed``)."""

from __future__ import annotations

import games
from marl_spec.search import SearchConfig
from marl_spec.search.config import resolved_sample_budget
from marl_spec.search.estimation import (
    AdaptiveEstimation,
    AdaptiveRule,
    Estimator,
    ExactModel,
    FixedSamples,
    PacSamples,
    estimator_of,
)
from marl_spec.search.high_nash_search import Proposals, default_sources, search_context


def test_the_config_names_one_estimator() -> None:
    default = SearchConfig()
    chosen = estimator_of(default)
    assert chosen == AdaptiveEstimation(AdaptiveRule(), "certify") and resolved_sample_budget(default) == "certify"
    assert estimator_of(SearchConfig(sample_budget="verify")) == AdaptiveEstimation(AdaptiveRule(), "verify")
    assert estimator_of(SearchConfig(candidates="paths")) == FixedSamples(2000)  # the published K
    assert estimator_of(SearchConfig(samples_per_pair=300)) == FixedSamples(300)
    assert estimator_of(SearchConfig(samples_per_pair="pac")) == PacSamples()
    assert estimator_of(SearchConfig(model="exact")) == ExactModel()
    assert all(isinstance(e, Estimator) for e in (chosen, FixedSamples(1), PacSamples(), ExactModel()))


def test_a_fixed_k_keeps_a_tenth_of_each_pair_to_fix_its_cells_and_runs_no_round() -> None:
    sc = games.scenario("single-lane", 1)
    config = SearchConfig(samples_per_pair=20, edge_steps=1000)
    context = search_context(sc.game, sc.specs, config, 0, None)
    estimate = FixedSamples(20).estimate(context, Proposals(context, default_sources("planned")))
    model = estimate.model
    assert estimate.samples_per_pair == 20 and estimate.rounds == () and estimate.rounds_json() == []
    assert estimate.incumbent is None and estimate.certificate is None and estimate.sets_of is None
    assert model.num_samples == context.sampler.counts("estimation")["estimation"] == model.num_states * 8 * 20
    assert model.heldout_counts is not None
    assert all(int(c.sum()) == 18 for row in model.heldout_counts for c in row)  # 20 − 20 // 10
    assert len(estimate.punishment.deviated_values) == 3
