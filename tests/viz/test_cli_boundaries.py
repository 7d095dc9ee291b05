"""The command line fails fast and loses nothing: every error whose cause can be seen before the
work comes before it (render's deviation and frames, profile's --json, bench's records folder,
check's oversized input), a result of another game is refused, and a result that cannot be
written anywhere is printed instead of lost."""

from __future__ import annotations

import errno
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

from marl_spec import cli_support
from marl_spec.bench import harness, profile
from marl_spec.cli import main
from marl_spec.cli_support import CliError, save_json
from marl_spec.viz import render, replay


def _err_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.fixture
def result_file(intersection_result: dict[str, Any], tmp_path: Path) -> Path:
    path = tmp_path / "result.json"
    path.write_text(json.dumps(intersection_result))
    return path


@pytest.fixture
def no_replay(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the replay (or the drawing) started although an argument was invalid")

    monkeypatch.setattr(render, "make_renderer", boom)
    monkeypatch.setattr(replay, "exact_best_response", boom)
    monkeypatch.setattr(replay, "play_episode", boom)


@pytest.mark.parametrize(("flags", "message"), [
    (["--deviate", "agent_7"], "unknown agent 'agent_7'"),
    (["--deviate", "03"], "unknown agent '03'"),
    (["--deviate", "1", "--deviation-action", "99"], "deviation_action must be in 0..1 for agent_1, got 99"),
    (["--deviate", "1", "--deviation-action", "-1"], "deviation_action must be in 0..1"),
    (["--deviation-action", "1"], "--deviation-action needs --deviate"),
    (["--frames", "21"], "frames 21 out of range: the replay has frames 0..20"),
    (["--frames", "0,5,400"], "frames 400 out of range"),
    (["--frames", "-1"], "--frames expects frame numbers >= 0"),
])
def test_render_checks_its_arguments_before_the_replay(
    flags: list[str],
    message: str,
    result_file: Path,
    tmp_path: Path,
    no_replay: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    t0 = time.perf_counter()
    assert main(["render", str(result_file), "--out", str(tmp_path / "r.png"), *flags]) == 2
    assert message in _err_lines(capsys)[0]
    assert time.perf_counter() - t0 < 2.0  # the record's load only (the replay would fail the test at once)


def test_profile_json_into_a_folder_is_refused_before_profiling(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(profile, "profile_run", lambda *a, **k: pytest.fail("profiled although --json is a folder"))
    folder = tmp_path / "out.json"
    folder.mkdir()
    assert main(["profile", "intersection", "--spec", "1", "--json", str(folder)]) == 2
    line = _err_lines(capsys)[0]
    assert f"--json {str(folder)!r} is a folder" in line and ".tmp" not in line
    assert main(["profile", "intersection", "--spec", "1", "--json", str(tmp_path)]) == 2
    assert "expected a file ending in .json" in _err_lines(capsys)[0]


def test_bench_into_a_read_only_records_folder_is_refused_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = tempfile.mkstemp

    def read_only_runs(*args: Any, **kwargs: Any) -> Any:  # root writes anywhere: refuse as a read-only mount would
        if "runs" in Path(str(kwargs.get("dir", ""))).parts:
            raise PermissionError(errno.EACCES, "Permission denied")
        return real(*args, **kwargs)

    monkeypatch.setattr(cli_support.tempfile, "mkstemp", read_only_runs)
    monkeypatch.setattr(harness, "run_grid", lambda *a, **k: pytest.fail("a run started"))
    argv = ["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "high-nash", "--runs", "1",
            "--out", str(tmp_path / "results"), "--quiet"]
    assert main(argv) == 2
    line = _err_lines(capsys)[0]
    assert "the records' folder" in line and "runs/single-lane/phi1/high-nash" in line and "Permission denied" in line


def test_check_refuses_an_oversized_file_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.truncate(50_000_000)
    t0 = time.perf_counter()
    assert main(["check", str(big)]) == 2
    assert time.perf_counter() - t0 < 0.5
    line = _err_lines(capsys)[0]
    assert str(big) in line and "more than the 40 MB" in line


@pytest.mark.parametrize(("game", "spec"), [("gridworld", "1"), ("intersection", "4"), ("single-lane", "1")])
def test_graph_refuses_a_result_of_another_scenario(game: str, spec: str, result_file: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["graph", game, "--spec", spec, "--result", str(result_file), "--out", str(tmp_path / "g.svg")]) == 2
    assert "is a result of Intersection φ1" in _err_lines(capsys)[0]
    assert not (tmp_path / "g.svg").exists()


def test_a_result_that_cannot_be_written_anywhere_is_printed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    from marl_spec import jsonio

    def full(*args: Any, **kwargs: Any) -> Any:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(jsonio, "write_json_atomic", full)
    monkeypatch.setattr(cli_support.tempfile, "mkstemp", full)  # TMPDIR full too
    target = tmp_path / "r.json"
    with pytest.raises(CliError) as info:
        save_json(target, {"welfare": 0.5, "policy": {"type": "NashPolicy"}})
    message = str(info.value)
    assert f"could not write {str(target)!r} (No space left on device)" in message
    assert "printed on stdout" in message
    assert json.loads(capsys.readouterr().out) == {"welfare": 0.5, "policy": {"type": "NashPolicy"}}
    assert list(tmp_path.iterdir()) == []


def test_a_result_kept_in_the_temporary_folder_is_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from marl_spec import jsonio

    monkeypatch.setattr(jsonio, "write_json_atomic", lambda *a: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)
    with pytest.raises(CliError) as info:
        save_json(tmp_path / "sub" / "r.json", {"a": [1, 2]})
    kept = Path(str(info.value).rsplit(" ", 1)[1])
    assert kept.parent == tmp_path and json.loads(kept.read_text()) == {"a": [1, 2]}


@pytest.mark.parametrize("formats", ["nosuch", "png,docx", "PNG,svg,bmp"])
def test_plot_refuses_an_unknown_format_before_any_figure(formats: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from marl_spec.viz import plots

    monkeypatch.setattr(plots, "load_runs", lambda *a, **k: pytest.fail("read the runs although a format is unknown"))
    (tmp_path / "runs").mkdir()
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "plots"), "--formats", formats]) == 2
    assert "is not one of avif, eps" in _err_lines(capsys)[0]


def test_graph_refuses_a_result_relabelled_to_another_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import games
    from marl_spec.run_result import run_record
    from marl_spec.search import high_nash_search

    sc = games.scenario("intersection", 4)
    small = {"edge_steps": 3000, "rollouts": 50, "samples_per_pair": 200, "candidates": "paths"}
    result = high_nash_search(sc.game, sc.specs, seed=0, **small)
    record = run_record(result, game=sc.name, spec=1, variant=sc.variant, seed=0, settings=small, include_policy=True)
    path = tmp_path / "relabelled.json"  # a φ4 result whose spec field says φ1
    path.write_text(json.dumps(record))
    assert main(["graph", "intersection", "--spec", "1", "--result", str(path), "--out", str(tmp_path / "g.svg")]) == 2
    assert "names Intersection φ1: " in _err_lines(capsys)[0] and not (tmp_path / "g.svg").exists()
    record["policy"] = None  # the record's own specs field tells it as well
    path.write_text(json.dumps(record))
    assert main(["graph", "intersection", "--spec", "1", "--result", str(path), "--out", str(tmp_path / "g.svg")]) == 2
    assert "computed for" in _err_lines(capsys)[0]


@pytest.mark.parametrize("flags", [["--epsilon", "nan"], ["--epsilon", "0"], ["--p", "1.5"], ["--p", "-1"]])
def test_check_refuses_its_flags_before_reading_the_file(flags: list[str], result_file: Path,
                                                         monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from marl_spec.viz import common

    monkeypatch.setattr(common, "load_result", lambda *a, **k: pytest.fail("read the result although a flag is bad"))
    assert main(["check", str(result_file), *flags]) == 2
    assert f"{flags[0]} must be in (0.0, 1.0]" in _err_lines(capsys)[0]


@pytest.mark.parametrize("flags", [["--deviate", "agent_7"], ["--frames", "0,99"],
                                   ["--deviate", "0", "--deviation-action", "5"]])
def test_render_loads_no_policy_before_its_arguments_are_checked(
    flags: list[str], result_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(render, "load_policy_record", lambda *a, **k: pytest.fail("loaded the policy first"))
    assert main(["render", str(result_file), "--out", str(tmp_path / "r.png"), *flags]) == 2
    assert _err_lines(capsys)[0].startswith("marl-search: error: ")


def test_the_viz_api_refuses_results_and_seeds_by_name(intersection_result: dict[str, Any]) -> None:
    import games
    from marl_spec.errors import PolicyFormatError
    from marl_spec.viz.common import load_result
    from marl_spec.viz.graphs import graph_for

    phi4 = games.scenario("intersection", 4)
    with pytest.raises(PolicyFormatError, match="computed for"):  # a φ1 result on φ4's graph
        graph_for(phi4.specs, result=intersection_result)
    graph_for(games.scenario("intersection", 1).specs, result=intersection_result)
    with pytest.raises(TypeError, match="a result must be a path or a loaded result JSON"):
        load_result(5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        render.render_rollout(intersection_result, seed=-1)
