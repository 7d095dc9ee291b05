"""Re-certifying a saved policy from fresh samples: the API on random games, the CLI's exit codes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import games
from marl_spec import high_nash_search
from marl_spec.certificate.check import check_generator, check_result
from marl_spec.cli import main
from marl_spec.evaluation import exact_scores

from .random_games import RandomPolicy, TableGame


@pytest.mark.parametrize("seed", range(4))
def test_the_fresh_bound_covers_the_exact_epsilon_min(seed: int) -> None:
    game = TableGame(seed, rare=0.05)
    policy = RandomPolicy(seed)
    report = check_result(game, game.specs(), policy, samples_per_pair=300, p=0.05, seed=seed, epsilon=0.05)
    exact = exact_scores(game, game.specs(), policy)
    assert report.epsilon_bound >= exact.epsilon_min - 1e-9
    for agent, b in report.certificate.agents.items():
        assert b["J_lower"] <= exact.scores[agent] + 1e-9
        assert b["deviation_upper"] >= exact.best_response[agent] - 1e-9
    # every simulator step of the fresh estimate is counted: |S̃| · |A| · K
    assert report.samples == report.states * 4 * 300 == report.certificate.samples
    assert report.split == 30 and report.certificate.heldout_samples == report.states * 4 * 270
    assert report.certified == (report.epsilon_bound <= 0.05)


class StationaryPolicy(RandomPolicy):
    """A pure joint action per state (no memory, no clock): 1 + 2 + 2 of the 9 joint actions played or
    deviated to in each state."""

    def action_distribution(self, memory: Any, state: Any, t: int) -> dict[tuple[int, int], float]:
        return super().action_distribution((-1, 0), state, 0)

    def next_memory(self, memory: Any, state: Any, joint_action: Any, next_state: Any, t: int) -> Any:
        return (-1, 0)


@pytest.mark.parametrize("seed", range(4))
def test_sampling_only_what_the_policy_and_its_deviations_play_stays_sound(seed: int) -> None:
    game = TableGame(seed, states=8, actions=3, rare=0.05)
    policy = StationaryPolicy(seed, actions=3, mixed=False)
    full = check_result(game, game.specs(), policy, samples_per_pair=200, seed=seed)
    part = check_result(game, game.specs(), policy, samples_per_pair=200, seed=seed, reachable=True)
    exact = exact_scores(game, game.specs(), policy)
    assert part.reachable and part.samples == part.pairs_sampled * 200
    assert part.samples <= full.samples * 5 // 9  # 5 of 9 joint actions where the full BFS samples all
    assert part.epsilon_bound >= exact.epsilon_min - 1e-9
    for agent, b in part.certificate.agents.items():
        assert b["J_lower"] <= exact.scores[agent] + 1e-9 and b["deviation_upper"] >= exact.best_response[agent] - 1e-9


def test_the_check_draws_from_a_stream_of_its_own() -> None:
    game = TableGame(3)
    policy = RandomPolicy(3)
    a, b = (check_result(game, game.specs(), policy, samples_per_pair=40, seed=1) for _ in range(2))
    c = check_result(game, game.specs(), policy, samples_per_pair=40, seed=2)
    assert a.epsilon_bound == b.epsilon_bound  # one seed, one answer
    assert a.certificate.agents != c.certificate.agents  # another seed, other draws
    # seed S of a check is not the stream a search seeded with S draws from
    assert (
        check_generator(0).integers(2**31, size=4).tolist() != np.random.default_rng(0).integers(2**31, size=4).tolist()
    )


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"samples_per_pair": 1}, "at least 2"),
    ({"samples_per_pair": 0}, "positive integer"),
    ({"p": 1.0}, "p must be in"),
    ({"p": 0.0}, "p must be in"),
    ({"epsilon": 0.0}, "epsilon"),
    ({"seed": -1}, "seed"),
])
def test_bad_arguments_are_refused_before_any_sample(kwargs: dict[str, Any], match: str) -> None:
    game = TableGame(0)
    with pytest.raises(ValueError, match=match):
        check_result(game, game.specs(), RandomPolicy(0), **{"samples_per_pair": 10, **kwargs})


def test_a_policy_for_other_agents_is_refused() -> None:
    game = TableGame(0)
    policy = RandomPolicy(0)
    policy.agents = ["x", "y"]
    with pytest.raises(ValueError, match="agents"):
        check_result(game, game.specs(), policy, samples_per_pair=10)


@pytest.fixture(scope="module")
def single_lane_record(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A result file as `marl-search run single-lane --spec 1` writes it (default settings)."""
    sc = games.scenario("single-lane", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0)
    assert result.found
    data = result.to_json(include_policy=True)
    data.update(game=sc.name, spec=sc.k, variant=sc.variant, seed=0, status="ok")
    path = tmp_path_factory.mktemp("check") / "sl1.json"
    path.write_text(json.dumps(data))
    return path


def test_check_exits_0_when_certified_and_writes_its_report(single_lane_record: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report.json"
    assert main(["check", str(single_lane_record), "--samples", "6000", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "certified: ε̄ = " in printed and "not certified" not in printed
    report = json.loads(out.read_text())
    assert report["certified"] and report["epsilon"] == 0.05 and report["epsilon_bound"] <= 0.05
    assert report["samples"] == report["states"] * 8 * 6000  # 2³ joint actions per state
    assert set(report["certificate"]["agents"]) == {"agent_0", "agent_1", "agent_2"}


def test_check_exits_1_when_not_certified_and_exact_is_below_the_bound(single_lane_record: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(single_lane_record), "--samples", "200", "--exact", "--seed", "3"]) == 1
    printed = capsys.readouterr().out
    bound = float(printed.split("ε̄ = ", 1)[1].split()[0])
    exact = float(printed.split("exact ε_min on the true model: ", 1)[1].split()[0])
    assert "not certified" in printed and bound > 0.05
    assert bound >= exact
    assert "J ≥ " in printed and "dev ≤ " in printed


def test_a_smaller_epsilon_flag_overrides_the_records(single_lane_record: Path) -> None:
    assert main(["check", str(single_lane_record), "--samples", "6000", "--epsilon", "0.001"]) == 1


def test_bad_input_exits_2(single_lane_record: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(single_lane_record.read_text())
    no_policy = tmp_path / "no_policy.json"
    no_policy.write_text(json.dumps({**data, "policy": None}))
    no_epsilon = tmp_path / "no_epsilon.json"
    no_epsilon.write_text(json.dumps({**data, "config": {}}))
    not_json = tmp_path / "bad.json"
    not_json.write_text("{not json")
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({**data, "game": "no-such-game"}))
    record = str(single_lane_record)
    for argv, says in [
        ([str(tmp_path / "missing.json")], "does not exist"),
        ([str(not_json)], "not valid JSON"),
        ([str(no_policy)], "no policy"),
        ([str(no_epsilon), "--samples", "10"], "--epsilon"),
        ([str(unknown)], "unknown game"),
        ([record, "--samples", "1"], "--samples"),
        ([record, "--p", "1"], "p must be in"),
        ([record, "--seed", "-2"], "--seed"),
        ([record, "--out", str(tmp_path / "report.txt")], ".json"),
    ]:
        assert main(["check", *argv]) == 2, argv
        assert says in capsys.readouterr().err, argv


def test_check_reachable_prints_the_pairs_it_sampled(
    single_lane_record: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(single_lane_record), "--samples", "200", "--reachable", "--exact"]) == 1
    printed = capsys.readouterr().out
    assert "reachable pairs of 125 states" in printed
    bound = float(printed.split("ε̄ = ", 1)[1].split()[0])
    assert bound >= float(printed.split("exact ε_min on the true model: ", 1)[1].split()[0])
