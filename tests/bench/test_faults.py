"""The harness under faults: kill -9, SIGTERM and Ctrl-C, a second harness, corrupt records,
an errored run. Every grid here is tiny (MAQRM with a small step budget on Single Lane φ1)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from marl_spec.bench.records import inspect_record
from marl_spec.cli import main

RUNS = 6


def _bench(out: Path, steps: int, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "marl_spec.cli", "bench", "--games", "single-lane", "--specs", "1",
        "--algorithms", "maqrm", "--runs", str(RUNS), "--workers", "2", "--set", f"maqrm.steps={steps}",
        "--set", "maqrm.rollouts=20", "--out", str(out), *extra,
    ]


def _records(out: Path) -> list[Path]:
    return sorted((out / "runs" / "single-lane" / "phi1" / "maqrm").glob("seed*.json"))


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for a reaper counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in {"Z", "X"}


def _wait_for(condition: Callable[[], bool], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return False


def _start_and_catch_in_flight(out: Path, steps: int = 300_000) -> tuple[subprocess.Popen[str], list[int]]:
    proc = subprocess.Popen(_bench(out, steps, "--quiet"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    kids: list[int] = []

    def in_flight() -> bool:
        kids[:] = [k for k in _children(proc.pid) if _alive(k)]
        return bool(kids) and 1 <= len(_records(out)) <= RUNS - 2  # runs done and runs still to come

    assert _wait_for(in_flight, 60), "no run got going"
    return proc, kids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_leaves_no_orphan_and_a_restart_completes_without_rewriting(tmp_path: Path) -> None:
    out = tmp_path / "grid"
    proc, kids = _start_and_catch_in_flight(out, steps=250_000)
    proc.kill()
    proc.wait(10)
    assert _wait_for(lambda: not any(_alive(k) for k in kids), 10), "a run outlived its harness"
    before = {p.name: p.stat().st_mtime_ns for p in _records(out)}
    assert 1 <= len(before) < RUNS
    restart = subprocess.run(_bench(out, 250_000, "--quiet"), capture_output=True, text=True, timeout=300, check=False)
    assert restart.returncode == 0, restart.stderr
    after = _records(out)
    assert [p.name for p in after] == [f"seed{s}.json" for s in range(RUNS)]
    for path in after:
        record, problem = inspect_record(path)
        assert problem is None and record is not None and record["status"] == "ok"
        if path.name in before:  # finished before the kill: never written again
            assert path.stat().st_mtime_ns == before[path.name]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_stop_the_runs_write_tables_and_say_so(tmp_path: Path, signum: int, code: int) -> None:
    out = tmp_path / "grid"
    proc, kids = _start_and_catch_in_flight(out, steps=1_000_000)  # runs long enough to be caught in flight
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, (stderr, kids, len(_records(out)))
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in stderr, stderr
    assert not any(_alive(k) for k in kids)
    tables = (out / "tables.md").read_text()
    assert "maqrm" in tables  # the tables hold what finished


def test_a_second_harness_on_the_same_folder_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from marl_spec.bench.lifecycle import BenchLock

    with BenchLock(tmp_path):
        code = main(["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "maqrm", "--runs", "1",
                     "--set", "maqrm.steps=2000", "--out", str(tmp_path), "--quiet"])
        assert code == 2
        assert f"another marl-search bench (pid {os.getpid()}) is running" in capsys.readouterr().err
    assert not _records(tmp_path)
    assert not (tmp_path / "bench_command.txt").exists()


def test_corrupt_records_are_named_and_rerun_and_errors_exit_nonzero(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "maqrm", "--runs", "2",
            "--set", "maqrm.steps=2000", "--set", "maqrm.rollouts=10", "--out", str(tmp_path), "--quiet"]
    assert main(args) == 0
    first, second = _records(tmp_path)
    record = json.loads(first.read_text())
    first.write_text(json.dumps({**record, "welfare": "NaN?"}))
    second.write_text('{"status": "ok", "welf')
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    assert f"corrupt record {first} (welfare is 'NaN?'" in err and f"corrupt record {second} (not valid JSON" in err
    assert all(inspect_record(p)[1] is None for p in (first, second))
    # a run recorded as an error (here: written by a run that failed) makes bench exit 1, naming it
    from marl_spec.bench.runner import RunTask, error_record
    from marl_spec.jsonio import write_json_atomic

    task = RunTask(game="single-lane", spec=1, algorithm="maqrm", seed=0, out=str(tmp_path), settings={})
    write_json_atomic(first, error_record(task, "RuntimeError: the solver crashed"))
    assert main(args) == 1
    assert f"1 run(s) recorded as errors, e.g. {first}" in capsys.readouterr().err
    assert main([*args, "--rerun-errors"]) == 0


def test_bad_bench_arguments_are_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for extra in (["--workers", "0"], ["--set", "high-nash.bogus=1"], ["--set", "maqrm.steps=-5"], ["--specs", "99"],
                  ["--set", "high-nash.epsilon=1.5"], ["--timeout", "0"]):
        code = main(["bench", "--games", "single-lane", "--out", str(tmp_path / "x"), "--quiet", *extra])
        assert code == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("marl-search: error: "), (extra, err)
    assert not (tmp_path / "x" / "bench_command.txt").exists()


def test_a_record_folder_that_cannot_be_made_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "runs" / "single-lane" / "phi1").mkdir(parents=True)
    (tmp_path / "runs" / "single-lane" / "phi1" / "maqrm").write_text("a file where the folder should be")
    code = main(["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "maqrm", "nvi", "--runs", "1",
                 "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "runs/single-lane/phi1/maqrm" in err[0] and "is a file" in err[0], err
    assert not (tmp_path / "runs" / "single-lane" / "phi1" / "nvi" / "seed0.json").exists()  # no run started


def test_a_run_that_cannot_write_its_record_fails_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from marl_spec.bench import harness, runner

    def unwritable_maqrm(write: Callable[..., object]) -> Callable[..., object]:
        def fn(path: object, data: object) -> object:
            if "maqrm" in str(path):  # the folder went away while the grid ran (forked runs see this patch)
                raise OSError(30, "Read-only file system", str(path))
            return write(path, data)
        return fn

    monkeypatch.setattr(runner, "write_json_atomic", unwritable_maqrm(runner.write_json_atomic))
    monkeypatch.setattr(harness, "write_json_atomic", unwritable_maqrm(harness.write_json_atomic))
    code = main(["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "maqrm", "nvi", "--runs", "1",
                 "--set", "maqrm.steps=2000", "--set", "nvi.samples_per_pair=20", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert "1 run(s) without a record" in err and "maqrm/seed0.json" in err
    assert inspect_record(tmp_path / "runs" / "single-lane" / "phi1" / "nvi" / "seed0.json")[0]["status"] in (
        "ok",
        "no-equilibrium",
    )
