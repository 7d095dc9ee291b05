"""The planner's settings in the one settings tree (``SearchConfig.planner``) and the planner as a
candidate source (``search.planner.source``): what a search plans with, records and reads back,
what it refuses, the time it records and what it memoizes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

import games
from marl_spec.cli import main
from marl_spec.search import PlannedCandidates, PlannerConfig, SearchConfig, high_nash_search
from marl_spec.search.estimation import FixedSamples
from marl_spec.search.high_nash_search import Proposals, default_sources, search_config, search_context
from marl_spec.search.planner.config import EXACT_MARGIN_FRACTION, SAMPLED_MARGIN_FRACTION


def test_the_margin_fraction_follows_the_model_unless_it_is_set() -> None:
    game = games.scenario("single-lane", 4).game
    assert search_config(game, None, {}).planner.margin_fraction == SAMPLED_MARGIN_FRACTION == 0.5
    assert search_config(game, None, {"model": "exact"}).planner.margin_fraction == EXACT_MARGIN_FRACTION == 1.0
    chosen = PlannerConfig(margin_fraction=0.5)
    assert search_config(game, None, {"model": "exact", "planner": chosen}).planner == chosen
    assert PlannerConfig().fraction_on(exact=True) == 1.0
    assert PlannerConfig(margin_fraction=0.3).fraction_on(exact=True) == 0.3


def test_the_planner_settings_are_used_recorded_whole_and_read_back() -> None:
    sc = games.scenario("single-lane", 4)
    result = high_nash_search(sc.game, sc.specs, model="exact", planner=PlannerConfig(levels=(), swap_rounds=2))
    recorded = json.loads(json.dumps(result.to_json(include_policy=False)))["config"]["planner"]
    ran = PlannerConfig(levels=(), swap_rounds=2, margin_fraction=1.0)  # margin_fraction unset: the true model's
    assert recorded == {**dataclasses.asdict(ran), "levels": []}
    assert all(c["planner"]["options"] == 1 for c in result.candidates)  # no promise level: option 0 only
    assert search_config(sc.game, None, {"model": "exact", "planner": recorded}).planner == ran


@pytest.mark.parametrize(
    ("planner", "error", "message"),
    [
        ({"level": (0.1,)}, TypeError, r"planner has no setting\(s\) \['level'\]"),
        ("fast", TypeError, "planner must be a PlannerConfig"),
        (PlannerConfig(swap_rounds=-1), ValueError, "planner.swap_rounds must be an integer ≥ 0"),
        (PlannerConfig(max_candidates=0), ValueError, "planner.max_candidates must be an integer ≥ 1"),
        (PlannerConfig(margin_fraction=0.0), ValueError, r"planner.margin_fraction must be in \(0, 1\]"),
        (PlannerConfig(levels=(0.5, 2.0)), ValueError, "planner.levels must be a tuple of numbers in"),
        (PlannerConfig(discount=1.5), ValueError, r"planner.discount must be in \(0, 1\]"),
        (PlannerConfig(confidence=-1.0), ValueError, "planner.confidence must be a finite number ≥ 0"),
        (PlannerConfig(smoothing=1), ValueError, "planner.smoothing must be True or False"),  # type: ignore[arg-type]
    ],
)
def test_bad_planner_settings_are_refused_by_name_before_any_work(planner: Any, error: type, message: str) -> None:
    sc = games.scenario("single-lane", 4)
    with pytest.raises(error, match=message):
        high_nash_search(sc.game, sc.specs, model="exact", planner=planner)


def test_a_source_given_to_a_search_records_the_time_of_that_search_only() -> None:
    sc = games.scenario("single-lane", 4)
    source = PlannedCandidates()
    source.seconds = 1e6  # what earlier searches with this source spent
    result = high_nash_search(sc.game, sc.specs, model="exact", sources=[source])
    assert 0.0 < result.stats["planner_seconds"] < 1e3 and source.seconds > 1e6


def test_the_plans_are_memoized_on_the_model_object_not_on_its_id() -> None:
    sc = games.scenario("single-lane", 1)
    config = SearchConfig(samples_per_pair=20, edge_steps=1000)
    context = search_context(sc.game, sc.specs, config, 0, None)
    estimate = FixedSamples(20).estimate(context, Proposals(context, default_sources("planned")))
    on_model = dataclasses.replace(context, punishment=estimate.punishment)
    source = PlannedCandidates()
    first = source.candidates(on_model)
    assert source.candidates(on_model) is first  # the same model and margin: planned once
    copy = dataclasses.replace(estimate.punishment, model=dataclasses.replace(estimate.model))
    assert source.candidates(dataclasses.replace(context, punishment=copy)) is not first  # another model object


def test_the_planner_is_set_by_its_own_flags_and_recorded(tmp_path: Path) -> None:
    out = tmp_path / "sl4.json"
    argv = ["run", "single-lane", "--spec", "4", "--model", "exact", "--planner-levels", "--planner-swap-rounds", "2",
            "--no-planner-smoothing", "--quiet", "--no-evaluate", "--out", str(out)]
    assert main(argv) == 0
    record = json.loads(out.read_text())
    expected = {**dataclasses.asdict(PlannerConfig()), "levels": [], "swap_rounds": 2, "smoothing": False}
    assert record["config"]["planner"] == {**expected, "margin_fraction": 1.0}  # unset: the true model's
    assert record["settings"]["planner"] == expected
    argv[argv.index("--planner-levels") + 1: argv.index("--planner-levels") + 1] = ["0.1", "0.5"]
    assert main([*argv, "--planner-margin-fraction", "0.8"]) == 0
    planner = json.loads(out.read_text())["config"]["planner"]
    assert planner == {**expected, "levels": [0.1, 0.5], "margin_fraction": 0.8}
