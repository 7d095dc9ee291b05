"""One run record (marl_spec.run_result.run_record) for `marl-search run` and the benchmark harness:
the same fields and values for the same run, read back by ``from_json``, and the committed records
in results/ still sound and a subset of the shape written now; record files nested too deeply,
not UTF-8 or with fields of the wrong kind refused by name."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import games
from marl_spec.baselines import BaselineResult
from marl_spec.bench.records import inspect_record
from marl_spec.bench.runner import RunTask, run_task
from marl_spec.bench.tables import summarize
from marl_spec.cli import main
from marl_spec.jsonio import MAX_JSON_DEPTH, JSONFileError, read_json_file
from marl_spec.run_result import record_scenario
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


# --- record files at the boundary: generated files of each class ---------------------------------

def _not_utf8(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


def _deep_text(depth: int, opener: str) -> str:
    """JSON text nested ``depth`` lists or objects deep."""
    if opener == "[":
        return "[" * depth + "]" * depth
    return '{"a":' * depth + "1" + "}" * depth


deep_texts = st.builds(
    _deep_text, st.one_of(st.integers(MAX_JSON_DEPTH + 1, 3_000), st.just(100_000)), st.sampled_from(["[", "{"])
)
undecodable = st.binary(min_size=1, max_size=40).filter(_not_utf8)


@settings(max_examples=40, deadline=None)
@given(text=deep_texts)
def test_json_nested_too_deeply_names_the_file_and_never_recurses(text: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "deep.json"
        path.write_text(text, encoding="utf-8")
        with pytest.raises(JSONFileError, match=f"^record '{path}' is nested more than {MAX_JSON_DEPTH} levels deep$"):
            read_json_file(path, "record")
        assert inspect_record(path) == (None, f"nested more than {MAX_JSON_DEPTH} levels deep")


@settings(max_examples=40, deadline=None)
@given(prefix=st.sampled_from([b"", b'{"game": "', b"["]), junk=undecodable)
def test_a_record_that_is_not_utf8_names_the_file(prefix: bytes, junk: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "seed0.json"
        path.write_bytes(prefix + junk)
        with pytest.raises(JSONFileError, match=f"^record '{path}' is not UTF-8 text"):
            read_json_file(path, "record")
        record, problem = inspect_record(path)
        assert record is None and problem is not None and problem.startswith("not UTF-8 text")


def test_a_folder_or_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(JSONFileError, match="is a folder, not a file"):
        read_json_file(tmp_path, "record")
    with pytest.raises(JSONFileError, match="does not exist"):
        read_json_file(tmp_path / "none.json", "record")
    assert inspect_record(tmp_path / "none.json") == (None, None)


not_a_spec_number = st.one_of(
    st.none(),
    st.booleans(),
    st.floats(),
    st.text(max_size=3),
    st.integers(max_value=0),
    st.lists(st.integers(), max_size=2),
)


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(["spec", "game", "variant"]), value=not_a_spec_number)
def test_a_record_field_of_the_wrong_kind_is_named(field: str, value: object) -> None:
    record = {"game": "single-lane", "spec": 1, "variant": None, field: value}
    if (field == "variant" and (value is None or isinstance(value, str))) or (
        field == "game" and isinstance(value, str) and value
    ):
        return  # a variant of null or a name, and any non-empty game name, are of their kind
    with pytest.raises(ValueError, match=f"the result JSON's {field} field must be"):
        record_scenario(record)
