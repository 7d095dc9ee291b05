"""One benchmark run: (game, φk, algorithm, seed) → one JSON record, written atomically.

The record is ``marl_spec.run_result.run_record``'s (the shape of ``marl-search run``'s result
files, without the policy): ``game``, ``spec``, ``algorithm``, ``seed``, ``settings``, ``status``
("ok" | "timeout" | "error" | "no-equilibrium"), ``welfare``, ``scores``, ``epsilon_min``,
``epsilon_min_method`` ("exact" | "learned"), ``samples`` (simulator steps of the algorithm;
evaluation takes none from it), ``wall_time``, ``cpu_time``, …. ``welfare`` and ``scores`` are
those of the returned policy measured by the evaluator (exact on the true model where the game
has one); the algorithm's own estimates are kept as ``welfare_estimate`` / ``scores_estimate``;
HIGHNASHSEARCH's bound ε̄ on ε_min and what it is made of as ``epsilon_bound`` / ``certificate``.
A run killed at the timeout or failing gets a record of the same identity fields, with
``message`` saying why.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..jsonio import write_json_atomic
from ..markov.protocols import has_transition_model
from ..policy import JointPolicy
from ..published import default_settings
from ..run_result import record_identity, run_record
from ..scenarios import find_scenario

__all__ = ["RunTask", "run_task", "run_algorithm", "record_path", "timeout_record", "error_record"]


@dataclass(frozen=True)
class RunTask:
    """One cell-run of the grid."""

    game: str
    spec: int
    algorithm: str
    seed: int
    out: str
    """The results folder; the record goes to ``record_path(out, ...)``."""
    settings: dict[str, Any] = field(default_factory=dict)
    variant: str | None = None
    evaluate: bool = True

    @property
    def path(self) -> Path:
        return record_path(self.out, self.game, self.spec, self.algorithm, self.seed)

    @property
    def label(self) -> str:
        return f"{self.game} φ{self.spec} {self.algorithm} seed {self.seed}"


def record_path(out: str | os.PathLike[str], game: str, spec: int, algorithm: str, seed: int) -> Path:
    """``<out>/runs/<game>/phi<k>/<algorithm>/seed<s>.json``."""
    return Path(out) / "runs" / game / f"phi{spec}" / algorithm / f"seed{seed}.json"


def _base(task: RunTask) -> dict[str, Any]:
    return record_identity(
        game=task.game, spec=task.spec, variant=task.variant, algorithm=task.algorithm, seed=task.seed,
        settings=task.settings,
    )


def timeout_record(task: RunTask, seconds: float) -> dict[str, Any]:
    """The record of a run killed at its wall-clock limit."""
    return {
        **_base(task), "status": "timeout", "welfare": None, "scores": None, "epsilon_min": None,
        "epsilon_min_method": None, "samples": None, "wall_time": float(seconds), "cpu_time": None,
        "message": f"killed after {seconds:.0f} s (the harness' --timeout)",
    }


def error_record(task: RunTask, message: str, wall: float | None = None) -> dict[str, Any]:
    return {
        **_base(task), "status": "error", "welfare": None, "scores": None, "epsilon_min": None,
        "epsilon_min_method": None, "samples": None, "wall_time": wall, "cpu_time": None, "message": message,
    }


def run_algorithm(task: RunTask, scenario: Any) -> tuple[Any, dict[str, Any]]:
    """(the algorithm's result, the settings it ran with) for ``task`` on ``scenario``: the harness'
    defaults for the cell (``default_settings``) updated by the task's own settings.

    Raises:
        ValueError: an unknown algorithm.
    """
    settings = {**default_settings(task.game, task.spec, task.algorithm), **task.settings}
    if task.algorithm in ("high-nash", "high-nash-planned", "high-nash-exact"):
        from ..search import high_nash_search

        return high_nash_search(scenario.game, scenario.specs, seed=task.seed, **settings), settings
    if task.algorithm == "nvi":
        from ..baselines.nvi import nash_value_iteration

        return nash_value_iteration(scenario.game, scenario.specs, seed=task.seed, **settings), settings
    if task.algorithm == "maqrm":
        from ..baselines.maqrm import maqrm

        return maqrm(scenario.game, scenario.specs, seed=task.seed, **settings), settings
    raise ValueError(f"unknown algorithm {task.algorithm!r}")


EXACT_EVALUATION_BUDGET = 300.0
"""Seconds the exact evaluation of one run may take before the harness falls back to the
learned one (the thesis' method); the record says which was used and why."""


class _Budget(Exception):
    pass


def _evaluate(scenario: Any, policy: JointPolicy, task: RunTask) -> tuple[Any, str | None]:
    """Exact evaluation when the game has a true model and it fits the budget, else learned."""
    from ..evaluation import evaluate, learned_scores

    budget = EXACT_EVALUATION_BUDGET
    if not has_transition_model(scenario.game):
        return evaluate(scenario.game, scenario.specs, policy, exact=False, seed=task.seed), None
    if threading.current_thread() is not threading.main_thread():
        return evaluate(scenario.game, scenario.specs, policy, exact=True), None

    def on_alarm(signum: int, frame: Any) -> None:
        raise _Budget

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, budget)
    try:
        return evaluate(scenario.game, scenario.specs, policy, exact=True), None
    except _Budget:
        pass
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    ev = learned_scores(scenario.game, scenario.specs, policy, seed=task.seed)
    return ev, (
        f"exact evaluation exceeded its budget of {budget:.0f} s; learned evaluation used instead "
        f"(Monte Carlo {ev.details['episodes']} episodes, Q-learning best responses {ev.details['br_steps']} steps)"
    )


def run_task(task: RunTask, *, write: bool = True) -> dict[str, Any]:
    """Run one task in this process and (by default) write its record atomically.

    Errors inside the algorithm become an "error" record (with the traceback) rather than an
    exception, so one bad cell never stops a grid.
    """
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        scenario = find_scenario(task.game, task.spec, task.variant or None)
        result, settings = run_algorithm(task, scenario)
        ev = note = seconds = None
        if result.found and result.policy is not None and task.evaluate:
            t_eval = time.perf_counter()
            ev, note = _evaluate(scenario, result.policy, task)
            seconds = time.perf_counter() - t_eval
        record = run_record(
            result, game=task.game, spec=task.spec, variant=task.variant, seed=task.seed, settings=settings,
            algorithm=task.algorithm, evaluation=ev, evaluation_time=seconds, evaluation_note=note,
            wall_time=time.perf_counter() - wall0, cpu_time=time.process_time() - cpu0,
        )
    except Exception as exc:  # noqa: BLE001 - recorded, the grid goes on
        record = error_record(task, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", time.perf_counter() - wall0)
        record["cpu_time"] = time.process_time() - cpu0
    if write:
        write_json_atomic(task.path, record)
    return record
