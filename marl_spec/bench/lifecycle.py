"""The harness' life cycle: one harness per results folder, runs that cannot outlive it.

- ``BenchLock``: an exclusive ``flock`` on ``<out>/.bench.lock`` (the kernel drops it when the
  holder dies, even by SIGKILL, so a restart never finds a stale lock); a second harness on the
  same folder is refused, naming the holder's pid.
- ``stop_on_signals``: while a grid runs, SIGINT and SIGTERM are only remembered, and the
  harness loop's ``check_stop`` raises ``Stopped`` (a handler that raised could do so inside a
  finalizer, where Python swallows the exception and prints it).
- ``enter_run_process``: called first in every run process. It starts a process group of its
  own (so a timeout kills the run's solver subprocesses too), closes the harness' lock, and asks
  the kernel to SIGKILL the run when the harness dies (Linux ``PR_SET_PDEATHSIG``), so neither
  ``kill -9`` nor SIGTERM of the harness leaves orphans that would write records twice.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType

__all__ = ["BenchLock", "BenchLocked", "Stopped", "check_stop", "enter_run_process", "stop_on_signals"]

_PR_SET_PDEATHSIG = 1
_held: list[int] = []
"""File descriptors of the locks this process holds (closed in run processes)."""


class BenchLocked(RuntimeError):
    """Another harness holds the lock of this results folder."""


class BenchLock:
    """``with BenchLock(out):`` — hold ``<out>/.bench.lock`` for the duration of a grid."""

    def __init__(self, out: str | os.PathLike[str]) -> None:
        self.path = Path(out) / ".bench.lock"
        self.fd: int | None = None

    def __enter__(self) -> BenchLock:  # noqa: PYI034 - the class is final
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise BenchLocked(
                f"another marl-search bench (pid {holder}) is running on {str(self.path.parent)!r}; "
                "wait for it to finish or stop it first"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        _held.append(fd)
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        import fcntl

        if self.fd is not None:
            _held.remove(self.fd)
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return
    libc = ctypes.CDLL(libc_name, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def enter_run_process(harness_pid: int) -> None:
    """Set up a freshly forked run process (see the module docstring)."""
    os.setpgrp()
    for fd in _held:
        try:
            os.close(fd)
        except OSError:
            pass
    _held.clear()
    _die_with_parent()
    if os.getppid() != harness_pid:  # the harness died before the death signal was armed
        os._exit(1)
    # the harness handles Ctrl-C and SIGTERM for its runs: a run ends when the harness kills it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Stopped(BaseException):
    """The harness received SIGINT or SIGTERM (``signum``)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


_requested: list[int] = []


def _request_stop(signum: int, frame: object) -> None:
    _requested.append(signum)  # no exception here: the harness loop raises it at a safe point


def check_stop() -> None:
    """Raise ``Stopped`` if a stop signal arrived (even if its first exception was swallowed)."""
    if _requested:
        raise Stopped(_requested[-1])


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Inside the block SIGINT and SIGTERM make ``check_stop`` raise ``Stopped`` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _requested.clear()
    previous = {sig: signal.signal(sig, _request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _requested.clear()
