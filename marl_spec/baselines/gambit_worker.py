"""The pygambit worker of NVI's step-game solver: pygambit's C++ solvers in a child process.

The C++ solvers cannot be interrupted by signals, so they run in one persistent worker process
(``multiprocessing``, fork where available) that is killed and restarted lazily when a call
exceeds its timeout.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import multiprocessing.connection
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import DependencyNotInstalled, SolverError
from ..nash.normal_form import FloatArray

__all__ = [
    "MixedSolver", "gambit_all_equilibria", "gambit_logit_equilibrium", "Worker", "pygambit_available", "PYGAMBIT_MISSING",
]

MixedSolver = Callable[[FloatArray], Sequence[Sequence[Sequence[float]]]]
"""Runs in the worker: payoff array (n, m_1..m_n) → equilibria, each a list of n probability vectors."""

STARTUP_TIMEOUT = 120.0
"""Seconds a new worker may take to start and import pygambit."""


PYGAMBIT_MISSING = (
    "NVI needs pygambit for step games without a pure equilibrium of the highest welfare "
    '(mixed equilibria), and it is not installed: pip install "marl-spec[nvi]"'
)


def pygambit_available() -> bool:
    """Whether pygambit can be imported (checked without importing it, ≈2 s otherwise)."""
    return importlib.util.find_spec("pygambit") is not None


def _require_pygambit() -> Any:
    try:
        import pygambit  # type: ignore[import-untyped]
    except ImportError as exc:  # the nvi extra is not installed
        raise DependencyNotInstalled(PYGAMBIT_MISSING) from exc
    return pygambit


def _profiles(game: Any, result: Any) -> list[list[list[float]]]:
    return [[[float(eq[s]) for s in player.strategies] for player in game.players] for eq in result.equilibria]


def gambit_all_equilibria(payoffs: FloatArray) -> list[list[list[float]]]:
    """All equilibria pygambit can enumerate: ``enummixed_solve`` (2 players), else ``enumpoly_solve``."""
    gbt = _require_pygambit()
    game = gbt.Game.from_arrays(*[np.asarray(p, dtype=float) for p in payoffs])
    if payoffs.shape[0] == 2:
        result = gbt.nash.enummixed_solve(game, rational=False)
    else:
        result = gbt.nash.enumpoly_solve(game, use_strategic=True)
    return _profiles(game, result)


def gambit_logit_equilibrium(payoffs: FloatArray) -> list[list[list[float]]]:
    """One equilibrium by following the logit (quantal response) path (``logit_solve``)."""
    gbt = _require_pygambit()
    game = gbt.Game.from_arrays(*[np.asarray(p, dtype=float) for p in payoffs])
    return _profiles(game, gbt.nash.logit_solve(game, use_strategic=True))


def _preload() -> None:
    """Import pygambit (≈2 s) so that a worker is ready before its first timed call."""
    try:
        import pygambit  # noqa: F401
    except ImportError:
        pass  # reported by the solver functions themselves (DependencyNotInstalled)


def _worker_main(conn: multiprocessing.connection.Connection) -> None:  # pragma: no cover - child process
    _preload()
    conn.send(("ready", None))
    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        solver, payoffs = message
        try:
            conn.send(("ok", solver(payoffs)))
        except Exception as exc:  # noqa: BLE001 - any solver failure is reported to the parent, which counts it
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class Worker:
    """One persistent child process running solver calls with a hard wall-clock timeout."""

    def __init__(self, start_method: str | None) -> None:
        if start_method is None:
            start_method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self._context: Any = multiprocessing.get_context(start_method)
        self._process: Any = None
        self._conn: multiprocessing.connection.Connection | None = None
        self.starts = 0

    def _start(self) -> None:
        """Start the child and wait until it has imported pygambit (not counted in any timeout)."""
        if self._context.get_start_method() == "fork":
            _preload()  # forked children inherit the module: restarts after a timeout are cheap
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child,), daemon=True, name="nvi-step-solver")
        process.start()
        child.close()
        self._process, self._conn = process, parent
        self.starts += 1
        if not parent.poll(STARTUP_TIMEOUT):
            self.kill()
            raise SolverError(f"the step-game worker process did not start within {STARTUP_TIMEOUT:.0f}s")
        parent.recv()

    def call(self, solver: MixedSolver, payoffs: FloatArray, timeout: float) -> tuple[str, Any]:
        """("ok", result) | ("error", message) | ("timeout", None) | ("crash", exitcode)."""
        if self._process is None or not self._process.is_alive():
            self._start()
        assert self._conn is not None
        try:
            self._conn.send((solver, payoffs))
            if not self._conn.poll(timeout):
                self.kill()
                return "timeout", None
            status, value = self._conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError, OSError):
            code = self._process.exitcode if self._process is not None else None
            self.kill()
            return "crash", code
        return status, value

    def kill(self) -> None:
        if self._process is not None:
            self._process.kill()
            self._process.join(timeout=5)
        if self._conn is not None:
            self._conn.close()
        self._process, self._conn = None, None

    def close(self) -> None:
        if self._process is not None and self._process.is_alive() and self._conn is not None:
            try:
                self._conn.send(None)
                self._process.join(timeout=1)
            except (BrokenPipeError, OSError):
                pass  # the child is gone already; kill() below reaps it
        self.kill()
