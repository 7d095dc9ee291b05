"""The command line: argparse conventions, one-line errors with exit code 2, tracebacks only with
--debug, output paths checked before a search, nothing lost when a write fails, normal permissions."""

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

import marl_spec
from marl_spec import cli
from marl_spec.cli import main

SEARCH = sys.modules["marl_spec.search.high_nash_search"]

FAST = ["--edge-steps", "3000", "--rollouts", "50", "--samples-per-pair", "200", "--quiet"]


def _err_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.fixture
def no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the search started although the command was invalid")

    for name in ("estimate_model", "estimate_adaptively"):
        monkeypatch.setattr(SEARCH, name, boom)
    for source in (SEARCH.PathCandidates, SEARCH.PlannedCandidates):
        monkeypatch.setattr(source, "candidates", boom)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "intersection", "--spec", "1", "--sa", "100"], "unrecognized arguments: --sa 100 (did you mean '--spec'?)"),
        (["run", "intersection", "--spec", "1", "--seeed", "3"], "unrecognized arguments: --seeed 3 (did you mean '--seed'?)"),
        (["run", "intersection", "--spec", "x"], "argument --spec: invalid int value: 'x'"),
        (["bench", "--backend", "rya"], "invalid choice: 'rya'"),
        (["run", "intersection", "--spec", "1", "--sample-budget", "2.5"],
         """argument --sample-budget: expected "verify", "certify" or a number of samples from 1 to 1,000,000,000,000 (e.g. 2e6), got '2.5'"""),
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
    for argv in (["run", "intersectoin", "--spec", "1"], ["bench", "--games", "gridwrld"], ["list", "--game", "singlelane"]):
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
    assert "--frames 99: the replay has frames 0..20" in _err_lines(capsys)[0]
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
import sys, time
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
