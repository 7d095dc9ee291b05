"""Signals from the first line of ``marl-search``: SIGTERM and SIGINT at any moment of a run's
start-up give one line and exit 143 / 130, never a lost signal, a traceback or an "Exception
ignored in" line of the import system."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marl_spec.cli_support import EXIT_SIGINT, EXIT_SIGTERM, run_command

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "marl_search.py"
MESSAGE = {signal.SIGTERM: "marl-search: terminated (SIGTERM)", signal.SIGINT: "marl-search: interrupted (SIGINT)"}
CODE = {signal.SIGTERM: EXIT_SIGTERM, signal.SIGINT: EXIT_SIGINT}


def _interpreter_start_up() -> float:
    """Seconds before a bare interpreter runs its first line here (site packages included): a
    signal sent before that reaches Python's own defaults, not the script."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    return time.perf_counter() - t0


@pytest.mark.parametrize(("signum", "delays"), [
    (signal.SIGTERM, (0.05, 0.15, 0.3, 0.5)),
    (signal.SIGINT, (0.1, 0.25, 0.4)),
])
def test_a_signal_during_the_start_of_a_run_is_one_line_and_its_exit_code(
    signum: signal.Signals, delays: tuple[float, ...], tmp_path: Path
) -> None:
    start_up = _interpreter_start_up()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for delay in delays:
        proc = subprocess.Popen(  # a long run: it cannot end before the signal
            [
                sys.executable,
                str(SCRIPT),
                "run",
                "gridworld",
                "--spec",
                "5",
                "--quiet",
                "--out",
                str(tmp_path / "r.json"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
            text=True,
        )  # marl_search installs its SIGINT handler even when the caller ignores SIGINT (a background job)
        time.sleep(max(delay, 1.5 * start_up))
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
        assert (proc.returncode, err.strip().splitlines()) == (CODE[signum], [MESSAGE[signum]]), (delay, err)
        assert not (tmp_path / "r.json").exists()


class _SignalsInDel:
    """An object whose ``__del__`` receives ``signum``: an exception raised there would be lost."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        os.kill(os.getpid(), self.signum)
        for _ in range(1000):  # the handler runs here, inside __del__
            pass


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("after", ["returns at once", "keeps working"])
def test_a_signal_where_its_exception_would_be_swallowed_is_not_lost(
    signum: signal.Signals, after: str, capsys: pytest.CaptureFixture[str]
) -> None:
    def command() -> int:
        _SignalsInDel(signum)  # dropped at once: __del__ runs here
        gc.collect()
        if after == "keeps working":
            deadline = time.monotonic() + 2.0  # the signal is delivered again, outside __del__
            while time.monotonic() < deadline:
                time.sleep(0.005)
            pytest.fail("the deferred signal never came")
        return 0

    assert run_command(command, debug=False) == CODE[signum]
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [MESSAGE[signum]] and "Exception ignored" not in err
    time.sleep(0.05)  # a timer that would send the signal again has fired by now (into pytest's handlers)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_whose_exception_a_gc_callback_swallowed_is_sent_again(
    signum: signal.Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    fired: list[bool] = []

    def callback(phase: str, info: dict[str, int]) -> None:  # Python prints and drops what a gc callback raises
        if phase == "start" and not fired:
            fired.append(True)
            os.kill(os.getpid(), signum)
            for _ in range(1000):  # the handler runs here and raises: swallowed by the collector
                pass

    def command() -> int:
        gc.callbacks.append(callback)
        try:
            gc.collect()
        finally:
            gc.callbacks.remove(callback)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            time.sleep(0.005)
        pytest.fail("the swallowed signal was not sent again")

    assert run_command(command, debug=False) == CODE[signum]
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [MESSAGE[signum]] and "Exception ignored" not in err
