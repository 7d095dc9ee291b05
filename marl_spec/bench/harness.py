"""The benchmark harness: every (game, spec, algorithm, seed) in its own process, in parallel,
with a wall-clock timeout, resumable.

A run's record is written atomically by the process that ran it; a run killed at the timeout
gets a "timeout" record from the harness. Finished runs found in the output folder are not
rerun (``rerun_errors=True`` retries "error" records), so a killed harness loses at most the
runs in flight. Backends: ``process`` (local processes, each in its own process group so a
timeout also kills any solver subprocess it started) and ``ray`` (the optional extra; a local
cluster by default, ``address`` for a real one).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from ..errors import DependencyNotInstalled
from ..jsonio import write_json_atomic
from ..published import ALGORITHMS
from ..validation import positive_int
from .lifecycle import check_stop, enter_run_process, stop_on_signals
from .records import inspect_record
from .runner import RunTask, error_record, run_task, timeout_record

__all__ = ["grid", "pending_tasks", "run_grid", "read_record"]

EventCallback = Callable[[RunTask, dict[str, Any]], None]
CorruptCallback = Callable[[RunTask, str], None]

logger = logging.getLogger(__name__)


def grid(
    games: Iterable[tuple[str, Sequence[int]]],
    algorithms: Sequence[str],
    runs: int,
    out: str,
    *,
    settings: dict[str, dict[str, Any]] | None = None,
    first_seed: int = 0,
) -> list[RunTask]:
    """The tasks of a grid: for each game and spec, each algorithm, seeds first_seed … first_seed+runs−1.

    ``settings`` maps an algorithm to keyword overrides for every run of it.
    """
    for a in algorithms:
        if a not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {a!r}; choose from {', '.join(ALGORITHMS)}")
    if not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    settings = settings or {}
    # seed-major order: every cell gets its first run before any cell gets its second, so an
    # interrupted grid still covers every cell
    return [
        RunTask(game=g, spec=int(k), algorithm=a, seed=first_seed + r, out=str(out), settings=dict(settings.get(a, {})))
        for r in range(runs)
        for g, specs in games
        for k in specs
        for a in algorithms
    ]


def read_record(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A run record, or None if it is missing, unreadable or corrupt (see ``records.record_problem``)."""
    return inspect_record(path)[0]


def _report_corrupt(task: RunTask, problem: str) -> None:
    logger.warning("corrupt record %s (%s): the run is done again", task.path, problem)


def pending_tasks(
    tasks: Sequence[RunTask], *, rerun_errors: bool = False, on_corrupt: CorruptCallback | None = _report_corrupt
) -> list[RunTask]:
    """The tasks without a finished record (``rerun_errors``: "error" records count as unfinished).

    A corrupt record counts as unfinished and is reported, with its path, to ``on_corrupt``
    (default: a logged warning).
    """
    todo = []
    for task in tasks:
        rec, problem = inspect_record(task.path)
        if problem is not None and on_corrupt is not None:
            on_corrupt(task, problem)
        if rec is None or (rerun_errors and rec.get("status") == "error"):
            todo.append(task)
    return todo


def _finish(task: RunTask, record: dict[str, Any], on_event: EventCallback | None, *, write: bool = True) -> None:
    """A run is over: write its record atomically (unless the run wrote it) and report it."""
    if write:
        try:
            write_json_atomic(task.path, record)
        except OSError as exc:  # one unwritable record must not stop the grid
            record = {**record, "status": "error", "message": f"the record could not be written to {task.path}: {exc}"}
            logger.error("%s", record["message"])
    if on_event:
        on_event(task, record)


def _child(task: RunTask, harness_pid: int) -> None:
    enter_run_process(harness_pid)  # own process group, dies with the harness
    try:
        run_task(task)
    except OSError:  # the record could not be written: the harness records the failure
        os._exit(3)


def _kill_group(proc: multiprocessing.process.BaseProcess) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # type: ignore[arg-type]
    except (ProcessLookupError, PermissionError):
        pass
    proc.join(5)


def _start_more(
    queue: list[RunTask], running: dict[Any, tuple[RunTask, float]], workers: int, launch: Callable[[RunTask], Any]
) -> None:
    """Start queued tasks (``queue`` holds them last-first) until ``workers`` run; ``launch(task)``
    starts one and returns its handle, the key of ``running`` (values: task, start time)."""
    while queue and len(running) < workers:
        task = queue.pop()
        running[launch(task)] = (task, time.monotonic())


def _run_processes(tasks: Sequence[RunTask], workers: int, timeout: float | None, on_event: EventCallback | None) -> None:
    ctx = multiprocessing.get_context("fork")
    queue = list(reversed(tasks))
    running: dict[Any, tuple[RunTask, float]] = {}

    def launch(task: RunTask) -> Any:
        proc = ctx.Process(target=_child, args=(task, os.getpid()), name=task.label, daemon=False)
        proc.start()
        return proc

    try:
        while queue or running:
            _start_more(queue, running, workers, launch)
            time.sleep(0.05)
            check_stop()
            for proc in list(running):
                task, start = running[proc]
                elapsed = time.monotonic() - start
                if not proc.is_alive():
                    proc.join()
                    del running[proc]
                    rec = read_record(task.path)  # the run wrote it, unless its process died
                    died = rec is None
                    if died:
                        why = "could not write its record" if proc.exitcode == 3 else f"died with exit code {proc.exitcode}"
                        rec = error_record(task, f"the run's process {why}", elapsed)
                    _finish(task, rec, on_event, write=died)
                elif timeout is not None and elapsed > timeout:
                    _kill_group(proc)
                    del running[proc]
                    _finish(task, timeout_record(task, elapsed), on_event)
    except BaseException:
        for proc in running:
            _kill_group(proc)
        raise


def _run_ray(tasks: Sequence[RunTask], workers: int, timeout: float | None, on_event: EventCallback | None, address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise DependencyNotInstalled('the ray backend needs Ray: pip install "marl-spec[ray]"') from exc
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True, **kwargs)
    remote = ray.remote(max_calls=1, num_cpus=1)(lambda task: run_task(task, write=False))
    queue = list(reversed(tasks))
    running: dict[Any, tuple[RunTask, float]] = {}
    try:
        while queue or running:
            _start_more(queue, running, workers, remote.remote)
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
            check_stop()
            for ref in ready:
                task, start = running.pop(ref)
                try:
                    rec = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a crashed worker is an error record
                    rec = error_record(task, f"ray task failed: {exc}", time.monotonic() - start)
                _finish(task, rec, on_event)
            if timeout is not None:
                now = time.monotonic()
                for ref, (task, start) in list(running.items()):
                    if now - start > timeout:
                        ray.cancel(ref, force=True)
                        del running[ref]
                        _finish(task, timeout_record(task, now - start), on_event)
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def run_grid(
    tasks: Sequence[RunTask],
    *,
    workers: int = 1,
    timeout: float | None = None,
    backend: str = "process",
    address: str | None = None,
    rerun_errors: bool = False,
    on_event: EventCallback | None = None,
    on_corrupt: CorruptCallback | None = _report_corrupt,
) -> list[RunTask]:
    """Run every unfinished task; returns the tasks that were run.

    Args:
        tasks: the grid (see ``grid``).
        workers: runs in parallel.
        timeout: wall-clock seconds per run (None: no limit); a run over it is killed and
            recorded with status "timeout".
        backend: "process" or "ray".
        address: a Ray cluster address (ray backend; default: a local cluster).
        rerun_errors: also rerun tasks whose record says "error".
        on_event: called with (task, record) as each run finishes.
        on_corrupt: called with (task, problem) for each corrupt record found (it is rerun).

    Runs are processes of their own process group that die with the harness (see
    ``marl_spec.bench.lifecycle``); an exception here, KeyboardInterrupt included, kills the
    runs in flight, which leave no record and are run again by the next call; SIGINT and SIGTERM
    raise ``marl_spec.bench.lifecycle.Stopped`` (with its ``signum``).
    """
    workers = positive_int("workers", workers)
    if timeout is not None and not timeout > 0:
        raise ValueError(f"timeout must be positive (seconds), got {timeout!r}")
    todo = []
    for task in pending_tasks(tasks, rerun_errors=rerun_errors, on_corrupt=on_corrupt):
        try:
            Path(task.path).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # this run cannot leave a record; the others go on
            _finish(task, error_record(task, f"its record folder cannot be created: {exc}"), on_event, write=False)
            continue
        todo.append(task)
    if backend not in ("process", "ray"):
        raise ValueError(f"unknown backend {backend!r}; choose process or ray")
    with stop_on_signals():  # SIGINT / SIGTERM end in Stopped: the runs in flight are killed
        if backend == "process":
            _run_processes(todo, workers, timeout, on_event)
        else:
            _run_ray(todo, workers, timeout, on_event, address)
    return todo
