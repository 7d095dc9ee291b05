"""The ``marl-search`` console script: installs the signal handling before the library loads.

Importing marl_spec (numpy, scipy, networkx, ...) takes a second or more; a Ctrl-C or a SIGTERM in
that time would otherwise end in Python's KeyboardInterrupt traceback, an "Exception ignored in"
line of the import system, or a silent death by the signal, instead of the command line's one
line and exit code 130 / 143 (see ``marl_spec.cli_support``). Only the standard library's
``signal`` is loaded before the handlers are installed. A signal that arrives where its exception
would be swallowed is noted and reported once the import is over; the library's own handlers take
over inside ``marl_spec.cli_support.run_command`` (which reports the signals it receives).
"""

from __future__ import annotations

import signal
import sys
from types import FrameType

EXIT_SIGINT = 130
EXIT_SIGTERM = 143
_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_received: list[int] = []


class _Terminated(BaseException):
    """SIGTERM before the library's handler is installed."""


def _swallows(frame: FrameType | None) -> bool:
    """Whether an exception raised at ``frame`` would be printed as "Exception ignored" and lost:
    inside the import system's own code (its module-lock weakref callback), a weakref callback
    or a ``__del__`` (``marl_spec.cli_support.swallows_exceptions`` is the same test)."""
    innermost = True
    while frame is not None:
        code = frame.f_code
        if (innermost and code.co_filename.startswith("<frozen importlib")) or code.co_name == "__del__" \
                or code.co_filename.endswith(("weakref.py", "_weakrefset.py")):
            return True
        frame, innermost = frame.f_back, False
    return False


def _on_signal(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    if not _swallows(frame):  # else noted only: main() reports it when the import is over
        raise KeyboardInterrupt if signum == signal.SIGINT else _Terminated


def _unraisable(unraisable: sys.UnraisableHookArgs) -> None:
    """An exception Python swallowed: a signal's is not printed ("Exception ignored in ..."), it is
    in ``_received`` and reported once the import is over."""
    if not isinstance(unraisable.exc_value, (KeyboardInterrupt, _Terminated)):
        _previous_unraisable(unraisable)


_previous_unraisable = sys.unraisablehook


def _note(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)


def _settle() -> None:
    """From here on a signal is only noted (the outcome is being decided): no exception in the
    middle of the report."""
    for sig in _SIGNALS:
        signal.signal(sig, _note)


def _signalled() -> int:
    _settle()
    if _received[0] == signal.SIGINT:
        print("marl-search: interrupted (SIGINT)", file=sys.stderr)
        return EXIT_SIGINT
    print("marl-search: terminated (SIGTERM)", file=sys.stderr)
    return EXIT_SIGTERM


def main() -> int:
    """Entry point of ``marl-search``."""
    for sig in _SIGNALS:
        signal.signal(sig, _on_signal)
    sys.unraisablehook = _unraisable
    try:
        try:
            from marl_spec.cli import main as cli_main
        except Exception:  # e.g. an extension module that turned the KeyboardInterrupt into an ImportError
            if not _received:
                raise
        if _received:  # the signal came while the library loaded
            return _signalled()
        code = cli_main()
        # the library's handlers report their own signals; one that came around them is reported here
        if _received and code not in (EXIT_SIGINT, EXIT_SIGTERM):
            return _signalled()
        return code
    except (KeyboardInterrupt, _Terminated):
        if not _received:  # a KeyboardInterrupt raised by other means
            _received.append(signal.SIGINT)
        return _signalled()
    finally:
        _settle()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
