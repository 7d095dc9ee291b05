"""The command line: argparse conventions, one-line errors with exit code 2, tracebacks only with
--debug, output paths checked before a search (empty, special files, the command's own input),
nothing lost when a write fails, normal permissions, a quiet exit when stdout's reader goes, and
sample counts, game names and record files refused by class on generated inputs."""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import marl_spec
from marl_spec import cli
from marl_spec.cli import main
from marl_spec.jsonio import MAX_JSON_DEPTH
from marl_spec.search.estimation import AdaptiveEstimation, ExactModel, FixedSamples, PacSamples
from marl_spec.validation import MAX_COUNT

SEARCH = sys.modules["marl_spec.search.high_nash_search"]

FAST = ["--edge-steps", "3000", "--rollouts", "50", "--samples-per-pair", "200", "--quiet"]


def _err_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.fixture
def no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the search started although the command was invalid")

    for estimator in (AdaptiveEstimation, ExactModel, FixedSamples, PacSamples):  # the estimation stage
        monkeypatch.setattr(estimator, "estimate", boom)
    for source in (SEARCH.PathCandidates, SEARCH.PlannedCandidates):
        monkeypatch.setattr(source, "candidates", boom)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["run", "intersection", "--spec", "1", "--sa", "100"],
            "unrecognized arguments: --sa 100 (did you mean '--spec'?)",
        ),
        (
            ["run", "intersection", "--spec", "1", "--seeed", "3"],
            "unrecognized arguments: --seeed 3 (did you mean '--seed'?)",
        ),
        (["run", "intersection", "--spec", "x"], "argument --spec: invalid int value: 'x'"),
        (["bench", "--backend", "rya"], "invalid choice: 'rya'"),
        (
            ["run", "intersection", "--spec", "1", "--sample-budget", "2.5"],
            """argument --sample-budget: expected "verify", "certify" or a number of samples from 1 to """
            """1,000,000,000,000 (e.g. 2e6), got '2.5'""",
        ),
    ],
)
def test_usage_errors_show_the_subcommands_usage_and_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], no_search: None
) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: marl-search {argv[0]} ") and message in err


def test_unknown_commands_and_games_suggest_the_closest(capsys: pytest.CaptureFixture[str], no_search: None) -> None:
    with pytest.raises(SystemExit) as info:
        main(["lst"])
    assert info.value.code == 2 and "(did you mean 'list'?)" in capsys.readouterr().err
    for argv in (
        ["run", "intersectoin", "--spec", "1"],
        ["bench", "--games", "gridwrld"],
        ["list", "--game", "singlelane"],
    ):
        assert main(argv) == 2
        lines = _err_lines(capsys)
        assert len(lines) == 1 and "did you mean" in lines[0], argv
    assert main(["run", "intersection", "--spec", "99"]) == 2  # the same class, the same code


def test_version_and_help_texts(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"marl-search {marl_spec.__version__}"
    for command in ("run", "render", "graph", "plot", "list", "bench"):
        with pytest.raises(SystemExit):
            main([command, "-h"])
        text = " ".join(capsys.readouterr().out.split())
        assert not re.search(r"\(default[^)]*\) \(default", text), command  # one default per option, never two
        if command == "bench":
            assert "--backend {process,ray} process: local processes" in text


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "intersection", "--spec", "1", "--epsilon", "1.5"],
        ["run", "intersection", "--spec", "1", "--seed", "-1"],
        ["run", "intersection", "--spec", "1", "--max-candidates", "0"],
        ["run", "intersection", "--spec", "1", "--out", "{tmp}/a_file/result.json"],
        ["run", "intersection", "--spec", "1", "--out", "{tmp}"],
        ["render", "{tmp}/missing.json", "--out", "{tmp}/r.png"],
        ["render", "{tmp}/missing.json", "--out", "{tmp}/r.png", "--fps", "0"],
        ["render", "{tmp}/missing.json", "--out", "{tmp}/r.png", "--frames", "a,b"],
        ["render", "{tmp}/missing.json", "--out", "{tmp}/r.txt"],
        ["plot", "{tmp}/nothing"],
        ["graph", "intersection", "--spec", "1", "--out", "{tmp}/a_file/g.svg"],
    ],
)
def test_bad_input_is_one_line_and_exit_2_before_any_search(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], no_search: None
) -> None:
    (tmp_path / "a_file").write_text("not a folder")
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    lines = _err_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("marl-search: error: "), lines


def test_render_checks_frames_and_names_a_corrupt_file(intersection_result: dict[str, Any], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    result = tmp_path / "result.json"
    result.write_text(json.dumps(intersection_result))
    assert main(["render", str(result), "--out", str(tmp_path / "r.png"), "--frames", "99"]) == 2
    assert "frames 99 out of range: the replay has frames 0..20" in _err_lines(capsys)[0]
    assert main(["render", str(result), "--out", str(tmp_path / "r.png"), "--deviation-action", "1"]) == 2
    assert "--deviation-action needs --deviate" in _err_lines(capsys)[0]
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(result.read_text()[:5000])
    assert main(["render", str(corrupt), "--out", str(tmp_path / "r.png")]) == 2
    line = _err_lines(capsys)[0]
    assert str(corrupt) in line and "not valid JSON" in line


def test_tracebacks_only_with_debug(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def broken(args: Any) -> int:
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_cmd_list", broken)
    assert main(["list"]) == 3
    lines = _err_lines(capsys)
    assert lines == ["marl-search: error: internal error: RuntimeError: a bug (rerun with --debug for the traceback)"]
    assert main(["--debug", "list"]) == 3
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "RuntimeError: a bug" in err

    def interrupted(args: Any) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_cmd_list", interrupted)
    assert main(["list"]) == 130
    assert _err_lines(capsys) == ["marl-search: interrupted (SIGINT)"]


def test_a_failed_write_keeps_the_result_in_a_named_temp_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from marl_spec import jsonio as results

    def full_disk(path: Any, data: Any) -> Path:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results, "write_json_atomic", full_disk)
    out = tmp_path / "result.json"
    assert main(["run", "single-lane", "--spec", "1", "--out", str(out), *FAST]) == 2
    line = _err_lines(capsys)[0]
    assert f"could not write {str(out)!r} (No space left on device); the result is kept in " in line
    kept = Path(line.rsplit(" ", 1)[1])
    data = json.loads(kept.read_text())
    assert data["game"] == "single-lane" and data["policy"]["type"] == "NashPolicy"
    kept.unlink()


def test_result_files_get_the_usual_permissions(tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    old = os.umask(0o022)
    try:
        assert main(["run", "single-lane", "--spec", "1", "--out", str(out), "--no-evaluate", *FAST]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


def test_sigterm_during_a_run_is_one_line_and_exit_143(tmp_path: Path) -> None:
    code = (
        "import os, signal, threading; from marl_spec.cli import main; "
        "threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGTERM)).start(); "
        f"raise SystemExit(main(['run', 'gridworld', '--spec', '5', '--quiet', '--out', {str(tmp_path / 'r.json')!r}]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip().splitlines() == ["marl-search: terminated (SIGTERM)"]


# The child blocks inside the import of ``module`` (a finder that waits there) and says so on
# stderr; the Ctrl-C is sent then, so it lands while the library loads on every machine.
_BLOCKING_IMPORT = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as a terminal's Python starts, whatever the caller ignores
class _Blocks:
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            sys.stderr.write('loading\\n'); sys.stderr.flush(); time.sleep(120)
        return None
sys.meta_path.insert(0, _Blocks())
import marl_search
sys.argv = ['marl-search', 'list', '--graphs']
sys.exit(marl_search.main())
"""


@pytest.mark.parametrize("module", ["marl_spec.cli", "numpy"])
def test_ctrl_c_while_the_library_loads_is_one_line_and_exit_130(module: str) -> None:
    code = _BLOCKING_IMPORT.format(module=module)
    # the child's first line restores Python's own SIGINT handler: a background job (``cmd &`` in a
    # script) ignores SIGINT, and its children would inherit that
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    assert proc.stderr is not None
    line = b""
    while not line.endswith(b"\n"):  # unbuffered: nothing after this line is read ahead and lost
        chunk = os.read(proc.stderr.fileno(), 1)
        assert chunk, "the child ended before it loaded " + module
        line += chunk
    assert line == b"loading\n"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.decode().strip().splitlines() == ["marl-search: interrupted (SIGINT)"], err


# --- the command line's boundaries, on generated inputs of each class ----------------------------

SETTLE = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
too_big = st.integers(min_value=MAX_COUNT + 1, max_value=10**40).map(str)
not_a_count_text = st.one_of(
    too_big, st.sampled_from(["1e400", "inf", "nan", "-1", "0", "2.5", "1e13", "٣", "99999999999999999999"]),
)


def test_a_closed_stdout_is_a_quiet_exit() -> None:
    proc = subprocess.run(  # noqa: PLW1510 - the status is read from the output
        f"{sys.executable} -m marl_spec.cli list --specs | head -1; echo \"status ${{PIPESTATUS[0]}}\"",
        shell=True, executable="/bin/bash", capture_output=True, text=True, timeout=120,
    )
    first, status = proc.stdout.strip().splitlines()
    assert first.startswith("gridworld φ1") and status == "status 141" and proc.stderr == "", proc.stderr


@SETTLE
@given(flag=st.sampled_from(["--samples-per-pair", "--sample-budget"]), text=not_a_count_text)
def test_sample_counts_out_of_range_are_usage_errors(flag: str, text: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "intersection", "--spec", "1", flag, text])
    assert info.value.code == 2 and f"argument {flag}: expected" in capsys.readouterr().err


@SETTLE
@given(text=not_a_count_text.filter(lambda t: t.isascii() and t.lstrip("-").isdigit()))
def test_check_samples_out_of_range_are_refused(text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(tmp_path / "none.json"), "--samples", text]) == 2
    assert "--samples must be an integer from 2 to" in _err_lines(capsys)[0]


@SETTLE
@given(digits=st.text(st.characters(categories=["Nd"]).filter(lambda c: not c.isascii()), min_size=1, max_size=3),
       flag=st.sampled_from([["run", "intersection", "--spec", "1", "--seed"], ["run", "intersection", "--spec"],
                             ["check", "r.json", "--samples"]]))
def test_integer_flags_take_only_ascii_digits(digits: str, flag: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([*flag, digits])
    assert info.value.code == 2 and "invalid int value" in capsys.readouterr().err


@SETTLE
@given(name=st.from_regex(r"[a-z][a-z-]{0,11}", fullmatch=True).filter(
    lambda n: n not in ("gridworld", "intersection", "single-lane")))
def test_profile_all_with_an_unknown_game_exits_2_before_any_work(name: str, capsys: pytest.CaptureFixture[str],
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from marl_spec.bench import profile

    monkeypatch.setattr(profile, "profile_all", lambda *a, **k: pytest.fail("profiled an unknown game"))
    assert main(["profile", "--all", "--games", name]) == 2
    assert f"--games: unknown game {name!r}" in _err_lines(capsys)[0]


def test_profile_without_a_game_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["profile"]) == 2
    assert _err_lines(capsys) == ["marl-search: error: profile needs GAME and --spec K (or --all)"]


@SETTLE
@given(blank=st.text(alphabet=" \t", max_size=3), command=st.sampled_from(["run", "check", "render", "graph", "plot"]))
def test_an_empty_out_is_refused(blank: str, command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                 no_search: None) -> None:
    argv = {
        "run": ["run", "intersection", "--spec", "1"],
        "check": ["check", str(tmp_path / "r.json")],
        "render": ["render", str(tmp_path / "r.json")],
        "graph": ["graph", "intersection", "--spec", "1"],
        "plot": ["plot", str(tmp_path)],
    }[command]
    assert main([*argv, "--out", blank]) == 2
    assert "--out is empty" in _err_lines(capsys)[0]


@pytest.mark.parametrize("special", ["fifo", "/dev/null"])
def test_an_out_that_is_a_special_file_is_refused(special: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                  no_search: None) -> None:
    target = tmp_path / "fifo.json"
    if special == "fifo":
        os.mkfifo(target)
    else:
        target = Path(special)
    assert main(["run", "intersection", "--spec", "1", "--out", str(target)]) == 2
    assert "is a special file" in _err_lines(capsys)[0]
    assert special != "fifo" or stat.S_ISFIFO(target.stat().st_mode)


@SETTLE
@given(spelling=st.sampled_from(["same", "dot", "parent", "link"]))
def test_check_refuses_to_write_over_its_own_input(spelling: str, intersection_result: dict[str, Any], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "result.json"
    source.write_text(json.dumps(intersection_result))
    link = tmp_path / "link.json"
    if not link.exists():
        link.symlink_to(source)
    out = {
        "same": str(source),
        "dot": f"{tmp_path}/./result.json",
        "parent": f"{tmp_path}/../{tmp_path.name}/result.json",
        "link": str(link),
    }[spelling]
    before = source.read_bytes()
    assert main(["check", str(source), "--out", out]) == 2
    assert "is the command's own input" in _err_lines(capsys)[0] and source.read_bytes() == before


def _bad_record(kind: str, depth: int, record: dict[str, Any]) -> bytes:
    if kind == "deep":
        return (json.dumps(record)[:-1] + ', "extra": ' + "[" * depth + "]" * depth + "}").encode()
    if kind == "latin-1":
        return json.dumps(record).replace("intersection", "intersectión").encode("latin-1")
    return json.dumps({**record, "spec": {"null": None, "true": True, "float": 1.9, "text": "1"}[kind]}).encode()


@SETTLE
@given(kind=st.sampled_from(["deep", "latin-1", "null", "true", "float", "text"]),
       depth=st.one_of(st.integers(MAX_JSON_DEPTH + 1, 5_000), st.just(100_000)),
       command=st.sampled_from(["check", "render", "graph"]))
def test_bad_records_are_refused_naming_the_file_or_the_field(kind: str, depth: int, command: str,
                                                              intersection_result: dict[str, Any], tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(_bad_record(kind, depth, intersection_result))
    argv = {
        "check": ["check", str(path)],
        "render": ["render", str(path), "--out", str(tmp_path / "r.png")],
        "graph": ["graph", "intersection", "--spec", "1", "--result", str(path), "--out", str(tmp_path / "g.svg")],
    }[command]
    assert main(argv) == 2
    line = _err_lines(capsys)[0]
    if kind in ("deep", "latin-1"):
        assert str(path) in line and ("nested more than" in line or "not UTF-8 text" in line), line
    else:
        assert "the result JSON's spec field must be" in line, line


def test_the_estimation_rule_is_set_by_its_own_flags_and_recorded(tmp_path: Path) -> None:
    out = tmp_path / "sl1.json"
    main(["run", "single-lane", "--spec", "1", "--estimation-rollouts", "0", "--no-estimation-factored", "--quiet",
          "--no-evaluate", "--out", str(out)])
    record = json.loads(out.read_text())
    assert record["config"]["estimation"]["rollouts"] == 0 and record["config"]["estimation"]["factored"] is False
    assert record["settings"]["estimation"]["rollouts"] == 0 and "rollouts" not in record["certificate"]
