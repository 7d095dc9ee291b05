"""What every ``marl-search`` subcommand shares: the argument parser's conventions, exit codes,
one-line errors, output paths checked before any work, and writes that lose nothing.

Exit codes (one per class of outcome):

====  =====================================================================================
0     success
1     the command ran, but some of its runs failed (``bench``: a run recorded as "error")
2     usage or bad input: a bad flag or value, an unknown game or spec, an unreadable input
      file, an output path that cannot be written
3     an internal error (a bug: please report it with the ``--debug`` traceback)
130   interrupted by SIGINT (Ctrl-C)
141   stdout closed by its reader (``marl-search list | head -1``): a quiet exit, as SIGPIPE gives
143   terminated by SIGTERM
====  =====================================================================================

Errors are one line on stderr (``marl-search: error: ...``); ``--debug`` adds the traceback.

Output: every subcommand takes ``-v/--verbose`` (log each phase's start and end through
``logging``; ``-vv`` also debug messages) and ``-q/--quiet`` (no progress bars and no log lines
below warnings: only the result). Progress bars (tqdm, one per open phase of
``marl_spec.progress``) are drawn only when stderr is a terminal.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import json
import logging
import math
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from .progress import UNITS, PhaseLog

__all__ = [
    "EXIT_INTERNAL",
    "EXIT_OK",
    "EXIT_RUN_FAILED",
    "EXIT_SIGINT",
    "EXIT_SIGPIPE",
    "EXIT_SIGTERM",
    "EXIT_USAGE",
    "CliError",
    "Parser",
    "ProgressBars",
    "Terminated",
    "add_output_flags",
    "ascii_int",
    "check_output_dir",
    "check_output_file",
    "comma_list",
    "did_you_mean",
    "output",
    "parse_count",
    "run_command",
    "save_json",
    "swallows_exceptions",
]

EXIT_OK = 0
EXIT_RUN_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_SIGINT = 130
EXIT_SIGPIPE = 141
EXIT_SIGTERM = 143


class CliError(Exception):
    """A user-facing error of the command line: printed as one line, exit code 2."""


class Terminated(BaseException):
    """Raised in the main thread when the process receives SIGTERM."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def ascii_int(text: str) -> int:
    """``int(text)`` for an integer written in ASCII digits (``ValueError`` for any other, such as
    ``"٣"`` or ``"1_000"``, which ``int`` would take)."""
    body = text.strip()
    if not body.isascii() or "_" in body:
        raise ValueError(f"not an integer in ASCII digits: {text!r}")
    return int(body)


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with no abbreviations, the subcommand's usage on its errors,
    "did you mean" for unknown flags and choices, and exit code 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self.register("type", int, ascii_int)  # every type=int flag: int() would also read "٣" as 3
        self.subcommands: dict[str, Parser] = {}

    def add_subcommands(self, **kwargs: Any) -> Any:
        """``add_subparsers`` whose parsers are ``Parser`` too (remembered by name)."""
        kwargs.setdefault("parser_class", Parser)
        action = self.add_subparsers(**kwargs)
        self.subcommands = action.choices  # type: ignore[assignment]
        return action

    def error(self, message: str) -> NoReturn:
        """Print this parser's usage and the error (with a suggestion when one is close), exit 2."""
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}{self._suggestion(message)}\n")

    def _suggestion(self, message: str) -> str:
        if message.startswith("unrecognized arguments:"):
            words = message.split(":", 1)[1].split()
            flags = [w for w in words if w.startswith("-")]
            if flags:
                return did_you_mean(flags[0].split("=", 1)[0], self._option_strings())
        if "invalid choice:" in message:
            start = message.find("'") + 1
            word = message[start : message.find("'", start)]
            choices = [c for action in self._actions if action.choices for c in action.choices]
            return did_you_mean(word, [str(c) for c in choices])
        return ""

    def _option_strings(self) -> list[str]:
        return [s for action in self._actions for s in action.option_strings]

    def parse_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:  # type: ignore[override]
        """Unknown arguments are reported by the subcommand they were given to (with its usage)."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            owner = self.subcommands.get(getattr(ns, "command", None) or "", self)
            owner.error(f"unrecognized arguments: {' '.join(extras)}")
        return ns


def comma_list(text: str, flag: str, example: str) -> list[str]:
    """The entries of a comma-separated flag value (``--active agent_0,agent_2``), stripped.

    Raises:
        CliError: the value is blank or has an empty entry (``"0,,1"``, a trailing comma): a list
            the user did not mean is never read as a shorter one, nor as "all".
    """
    items = [item.strip() for item in text.split(",")]
    if not any(items):
        raise CliError(f"{flag} is empty: give a comma-separated list such as {example}")
    if not all(items):
        raise CliError(f"{flag} {text!r} has an empty entry: give a comma-separated list such as {example}")
    return items


def parse_count(text: str) -> int | None:
    """``text`` as a whole number (``2000``, ``2e6``), or None when it is none or out of any count's range."""
    text = text.strip()
    if not text.isascii() or len(text) > 40 or "_" in text:  # int() and float() would read "1_000"
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value == int(value) else None


def add_output_flags(parser: argparse.ArgumentParser) -> None:
    """``-v/--verbose`` (repeatable) and ``-q/--quiet``, which exclude each other."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="count", default=0,
                       help="log each phase's start and end (-vv: debug messages too)")
    group.add_argument("-q", "--quiet", action="store_true", help="no progress bars and no log lines: only the result")


_BAR = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}]"


class ProgressBars(PhaseLog):
    """The command line's progress reporter: one tqdm bar per open phase (nested phases below their
    parent) when ``bars`` is true, and ``PhaseLog``'s lines for ``-v``.

    Bars are redrawn at most every 0.2 s, so a report per state or step costs nothing measurable.
    """

    def __init__(self, bars: bool) -> None:
        super().__init__(logging.getLogger("marl_spec.progress"))
        self.bars_enabled = bars
        self.bars: dict[str, Any] = {}

    def opened(self, phase: str, total: int) -> None:
        super().opened(phase, total)
        if self.bars_enabled:
            from tqdm import tqdm

            self.bars[phase] = tqdm(
                total=total, desc=phase, unit=UNITS.get(phase, "units"), position=self.depth - 1, leave=False,
                dynamic_ncols=True, mininterval=0.2, bar_format=_BAR,
            )

    def updated(self, phase: str, done: int, total: int) -> None:
        bar = self.bars.get(phase)
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    def closed(self, phase: str, done: int, total: int, seconds: float) -> None:
        bar = self.bars.pop(phase, None)
        if bar is not None:
            bar.close()
        super().closed(phase, done, total, seconds)

    def write(self, line: str) -> None:
        """Print ``line`` on stdout without breaking the bars."""
        if self.bars:
            from tqdm import tqdm

            tqdm.write(line, file=sys.stdout)
        else:
            print(line, flush=True)


@contextlib.contextmanager
def output(args: argparse.Namespace) -> Iterator[ProgressBars]:
    """The subcommand's log level (``-v``, ``-q``) and its progress reporter, bars on a terminal only;
    every phase still open is closed when the block ends."""
    verbose, quiet = int(getattr(args, "verbose", 0) or 0), bool(getattr(args, "quiet", False))
    level = logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    loggers = [logging.getLogger(name) for name in ("marl_spec", "games")]  # ours only: -vv adds no other library's
    previous = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(level)
    reporter = ProgressBars(bars=sys.stderr.isatty() and not quiet)
    redirect: Any = contextlib.nullcontext()
    if reporter.bars_enabled and verbose:
        from tqdm.contrib.logging import logging_redirect_tqdm

        redirect = logging_redirect_tqdm()
    try:
        with redirect:
            try:
                yield reporter
            finally:
                reporter.close()
    finally:
        for lg, lvl in zip(loggers, previous):
            lg.setLevel(lvl)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _probe(folder: Path, what: str) -> None:
    """Create ``folder`` (and its parents) and a file in it, then remove the file: the only check
    that also holds for root, read-only mounts and full disks."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".marl-search-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CliError(f"{what} cannot be written: {exc.strerror or exc} ({str(folder)!r})") from None


def _named(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a ``Path``, refusing an empty or blank name (``Path('')`` would be the current folder)."""
    if not os.fspath(path).strip():
        raise CliError(f"{flag} is empty: give a path")
    return Path(path)


def check_output_dir(path: str | os.PathLike[str], flag: str = "--out") -> Path:
    """``path`` is a folder that exists and is writable, or can be created; raises ``CliError``."""
    target = _named(path, flag)
    if target.exists() and not target.is_dir():
        raise CliError(f"{flag} {str(target)!r} is a file, not a folder")
    _probe(target, f"{flag} {str(target)!r}")
    return target


def check_output_file(
    path: str | os.PathLike[str],
    flag: str = "--out",
    suffixes: Sequence[str] | None = None,
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """``path`` can be written: a name that is not empty, not a folder, not a special file (a FIFO,
    a device, a socket: a result must land in a regular file), not one of the command's
    ``inputs``, its folder writable or creatable, and (when given) one of ``suffixes``. Checked
    before any work, so a long computation never ends in a lost result."""
    target = _named(path, flag)
    if suffixes is not None and target.suffix.lower() not in suffixes:
        raise CliError(f"{flag} {str(target)!r}: expected a file ending in {', '.join(suffixes)}")
    if target.is_dir():
        raise CliError(f"{flag} {str(target)!r} is a folder; give a file name")
    if target.exists() and not target.is_file():
        raise CliError(f"{flag} {str(target)!r} is a special file (a FIFO, device or socket), not a regular file")
    for source in inputs:
        if _same_file(target, Path(source)):
            raise CliError(f"{flag} {str(target)!r} is the command's own input {str(source)!r}: give another file")
    if target.exists() and not os.access(target, os.W_OK):
        raise CliError(f"{flag} {str(target)!r} exists and is not writable")
    _probe(target.parent, f"{flag} {str(target)!r}")
    return target


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (through links too); False when either is missing."""
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def save_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` atomically to ``path`` (its temporary file beside it). If that fails (a full
    disk, a folder gone read-only), nothing computed is lost: the JSON is kept in a file of the
    temporary folder, or, when that cannot be written either, printed on stdout; the ``CliError``
    raised names the destination and where the result is."""
    from .jsonio import write_json_atomic

    try:
        return write_json_atomic(path, data)
    except OSError as exc:
        where = _keep(data)
        raise CliError(f"could not write {str(path)!r} ({exc.strerror or exc}); the result is kept in {where}") from exc


def _keep(data: Any) -> str:
    """Where ``data`` was kept: a new file in the temporary folder, or stdout."""
    from .jsonio import plain_number

    text = json.dumps(data, indent=1, default=plain_number) + "\n"
    kept: str | None = None
    try:
        fd, kept = tempfile.mkstemp(prefix="marl-search-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(kept, 0o666 & ~_umask())
        return kept
    except OSError:
        if kept is not None and os.path.lexists(kept):
            os.unlink(kept)
        sys.stdout.write(text)
        sys.stdout.flush()
        return "the JSON printed on stdout above (the temporary folder could not be written either)"


def swallows_exceptions(frame: FrameType | None) -> bool:
    """Whether an exception raised at ``frame`` would be printed as "Exception ignored" and lost:
    inside the import system's own code (its module-lock weakref callback), a weakref callback or
    a ``__del__`` (the console script ``marl_search.py`` has the same test for its first lines)."""
    innermost = True
    while frame is not None:
        code = frame.f_code
        if (innermost and code.co_filename.startswith("<frozen importlib")) or code.co_name == "__del__" \
                or code.co_filename.endswith(("weakref.py", "_weakrefset.py")):
            return True
        frame, innermost = frame.f_back, False
    return False


_SIGNAL_EXIT = {signal.SIGINT: EXIT_SIGINT, signal.SIGTERM: EXIT_SIGTERM}


def _signal_exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated()


def run_command(func: Callable[[], int], *, debug: bool, prog: str = "marl-search") -> int:
    """Run a subcommand: errors become one line and an exit code; tracebacks only with ``debug``.

    SIGTERM and SIGINT raise ``Terminated`` and ``KeyboardInterrupt`` in the main thread, except
    where Python would swallow the exception (``swallows_exceptions``): there the signal is sent
    again 10 ms later, as it is when Python swallowed its exception all the same (through
    ``sys.unraisablehook``: a gc callback). A signal whose exception was lost anyway is reported
    when the command returns: a signal is never lost.
    """
    received: list[int] = []
    main_thread = _in_main_thread()  # signal handlers can be installed from the main thread only
    relay = _Relay() if main_thread else None

    def on_signal(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if relay is not None and swallows_exceptions(frame):  # sent again in 10 ms, when it can no longer be lost
            relay.send_again(signum)
            return
        raise _signal_exception(signum)

    previous_hook = sys.unraisablehook

    def on_unraisable(unraisable: Any) -> None:
        """Python swallowed an exception (a gc callback, a ``__del__``, a weakref callback): when it is
        a signal's, it is sent again instead of printed as "Exception ignored in ..." and lost."""
        if relay is not None and received and isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
            relay.send_again(received[-1])
            return
        previous_hook(unraisable)

    previous: dict[int, Any] = {}
    if main_thread:
        # Ctrl-C (or kill -INT) interrupts even when the shell started us with SIGINT ignored
        previous = {sig: signal.signal(sig, on_signal) for sig in _SIGNAL_EXIT}
        sys.unraisablehook = on_unraisable
    try:
        code = _outcome(func, debug, prog, received)
    finally:
        for sig in previous:  # from here a signal is only noted: the outcome is being decided
            signal.signal(sig, lambda signum, frame: received.append(signum))
        if relay is not None:
            relay.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if main_thread:
            sys.unraisablehook = previous_hook
    if received and code not in _SIGNAL_EXIT.values():  # its exception was swallowed, or it came last
        signum = signal.Signals(received[0])
        _report(prog, "interrupted (SIGINT)" if signum == signal.SIGINT else "terminated (SIGTERM)", False, prefix="")
        return _SIGNAL_EXIT[signum]
    return code


class _Relay:
    """Sends a signal to this process again 10 ms after ``send_again``, from a thread started
    beforehand: the handler itself only writes a byte to a pipe (no lock taken, no thread started
    inside a handler that may have interrupted threading's own code)."""

    def __init__(self) -> None:
        self.read_end, self.write_end = os.pipe()
        self.open = True
        self.thread = threading.Thread(target=self._run, name="marl-search-signal-relay", daemon=True)
        self.thread.start()

    def send_again(self, signum: int) -> None:
        try:
            os.write(self.write_end, bytes([signum]))
        except OSError:
            pass

    def _run(self) -> None:
        while True:
            data = os.read(self.read_end, 1)
            if not data:
                return
            time.sleep(0.01)
            if self.open:
                os.kill(os.getpid(), data[0])

    def close(self) -> None:
        self.open = False
        os.close(self.write_end)
        self.thread.join()
        os.close(self.read_end)


def _outcome(func: Callable[[], int], debug: bool, prog: str, received: Sequence[int]) -> int:
    """``func()``'s exit code, or the exit code of what it raised (reported on one line). An error
    raised after a signal arrived is that signal's doing (e.g. a C extension that turned the
    ``KeyboardInterrupt`` of its import into an ``ImportError``): the signal is reported instead."""
    from .errors import MarlSpecError

    try:
        code = int(func())
        sys.stdout.flush()  # a reader that has gone shows here, not as an error at exit
        return code
    except BrokenPipeError:
        if not _stdout_closed():
            _report(prog, "Broken pipe", debug)
            return EXIT_USAGE
        _silence_stdout()
        return EXIT_SIGPIPE
    except KeyboardInterrupt:
        _report(prog, "interrupted (SIGINT)", debug, prefix="")
        return EXIT_SIGINT
    except Terminated:
        _report(prog, "terminated (SIGTERM)", debug, prefix="")
        return EXIT_SIGTERM
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if received:
            signum = signal.Signals(received[0])
            what = "interrupted (SIGINT)" if signum == signal.SIGINT else "terminated (SIGTERM)"
            _report(prog, what, debug, prefix="")
            return _SIGNAL_EXIT[signum]
        if isinstance(exc, (CliError, MarlSpecError, ValueError, OSError)):
            _report(prog, _one_line(exc), debug)
            return EXIT_USAGE
        _report(prog, f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", debug)
        return EXIT_INTERNAL


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader has closed it (``marl-search list | head -1``)."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll, or no real stdout
        return False


def _silence_stdout() -> None:
    """Point stdout at the null device, so that nothing left in its buffer fails again at exit."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (AttributeError, OSError, ValueError):
        pass


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.strerror or type(exc).__name__}: {exc.filename!r}"
    else:
        text = str(exc) or type(exc).__name__
    first, *rest = text.strip().splitlines() or [""]
    # a located spec error keeps its position on the one line
    return first if not rest else first + " | " + " ".join(line.strip() for line in rest if line.strip() and set(line.strip()) != {"^"})


def _report(prog: str, message: str, debug: bool, prefix: str = "error: ") -> None:
    if debug:
        traceback.print_exc()
    print(f"{prog}: {prefix}{message}", file=sys.stderr)
