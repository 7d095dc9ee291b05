"""One run record (marl_spec.run_result.run_record) for `marl-search run` and the benchmark harness:
the same fields and values for the same run, read back by ``from_json``, and the committed records
in results/ still sound and a subset of the shape written now."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import games
from marl_spec.baselines import BaselineResult
from marl_spec.bench.records import inspect_record
from marl_spec.bench.runner import RunTask, run_task
from marl_spec.bench.tables import summarize
from marl_spec.cli import main
from marl_spec.search import SearchResult

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {"candidates": "paths", "edge_steps": 3000, "rollouts": 50, "samples_per_pair": 200}
MACHINE = {"host", "wall_time", "cpu_time", "algorithm_wall_time", "algorithm_cpu_time", "evaluation_time"}


@pytest.fixture(scope="module")
def both(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    out = tmp_path_factory.mktemp("records")
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in SETTINGS.items()]
    args = ["run", "single-lane", "--spec", "1", "--seed", "2", *flags, "--quiet", "--out", str(out / "cli.json")]
    assert main(args) == 0
    cli = json.loads((out / "cli.json").read_text())
    task = RunTask(game="single-lane", spec=1, algorithm="high-nash", seed=2, out=str(out),
                   settings={k: v for k, v in SETTINGS.items() if k != "candidates"})
    bench = run_task(task)
    return cli, bench


def test_the_cli_and_the_harness_write_the_same_record(both: tuple[dict, dict]) -> None:
    cli, bench = both
    assert list(cli) == list(bench)
    assert cli["status"] == "ok" and cli["policy"] is not None and bench["policy"] is None
    for key in cli:
        if key in MACHINE or key == "policy":
            continue
        assert cli[key] == bench[key], key
    assert cli["epsilon_min_method"] == "exact" and cli["welfare"] is not None


def test_from_json_reads_the_record_back(both: tuple[dict, dict]) -> None:
    cli, bench = both
    sc = games.scenario("single-lane", 1)
    back = SearchResult.from_json(cli, sc.game)
    assert back.policy is not None and back.found and back.algorithm == "high-nash"
    assert back.welfare == cli["welfare_estimate"] and back.samples == cli["samples_by_phase"]
    assert back.wall_time == cli["algorithm_wall_time"] and back.deviations == cli["deviations"]
    assert SearchResult.from_json(bench).policy is None
    with pytest.raises(ValueError, match="status 'timeout' holds no result"):
        SearchResult.from_json({**bench, "status": "timeout"})


def test_a_baseline_record_reads_back_as_a_baseline_result(tmp_path: Path) -> None:
    task = RunTask(game="single-lane", spec=1, algorithm="maqrm", seed=0, out=str(tmp_path),
                   settings={"steps": 2000, "rollouts": 10})
    record = run_task(task)
    back = BaselineResult.from_json(record)
    assert back.algorithm == "maqrm" and back.samples == record["samples_by_phase"]
    assert back.config["steps"] == 2000 and back.welfare == record["welfare_estimate"]


def test_committed_records_still_load_and_are_a_subset_of_todays_shape(both: tuple[dict, dict]) -> None:
    _, bench = both
    paths = sorted((ROOT / "results" / "runs").rglob("seed*.json"))
    if not paths:
        pytest.skip("no committed records")
    for path in paths:
        record, problem = inspect_record(path)
        assert problem is None, (path, problem)
        if record["status"] == "ok":
            assert set(record) - {"evaluation_note"} <= set(bench), path  # today's record only adds fields
    cells = summarize(ROOT / "results")
    assert {(r["game"], r["spec"], r["algorithm"]) for r in (json.loads(p.read_text()) for p in paths)} <= set(cells)
