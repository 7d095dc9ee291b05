"""``marl-search bench``: the grid of (game, spec, algorithm, seed) runs, a progress bar, status
lines, ``results/tables.md`` and a compact table on the terminal."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
from collections import defaultdict
from typing import Any

from ..cli_support import (
    EXIT_OK,
    EXIT_RUN_FAILED,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    CliError,
    Terminated,
    ascii_int,
    check_output_dir,
    did_you_mean,
    output,
)
from ..published import ALGORITHMS, DEFAULT_ALGORITHMS
from ..scenarios import all_scenarios

__all__ = ["add_bench_parser"]


def _split(values: list[str] | None, flag: str) -> list[str]:
    """The names of a list flag (``--games a b`` or ``--games a,b``); a flag given with nothing in
    it is an error, not "all"."""
    out: list[str] = []
    for v in values or []:
        out.extend(x for x in v.replace(",", " ").split() if x)
    if values is not None and not out:
        raise CliError(f"{flag} is empty: give one or more names, or leave the flag out for all")
    return out


def _parse_overrides(items: list[str] | None) -> dict[str, dict[str, Any]]:
    """``ALG.KEY=VALUE`` (VALUE parsed as JSON when it can be, e.g. 100000, 0.2, "pac")."""
    out: dict[str, dict[str, Any]] = defaultdict(dict)
    for item in items or []:
        head, sep, value = item.partition("=")
        alg, dot, key = head.partition(".")
        if not sep or not dot or alg not in ALGORITHMS or not key:
            hint = did_you_mean(alg, ALGORITHMS) if dot else ""
            raise CliError(f"--set expects ALGORITHM.KEY=VALUE with ALGORITHM in {', '.join(ALGORITHMS)}; got {item!r}{hint}")
        try:
            parsed = json.loads(value)
        except ValueError:
            parsed = value
        out[alg][key] = parsed
    return dict(out)


def add_bench_parser(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="run the benchmark grid (Tables 6.1-6.3), resumably, and write results/tables.md",
        description="Every (game, spec, algorithm, seed) in its own process with a wall-clock timeout; finished "
        "runs in --out are not rerun. Writes one JSON per run under OUT/runs/ and OUT/tables.md.",
    )
    p.add_argument("--games", nargs="+", default=None, help="games (default: all built-in), e.g. intersection gridworld")
    p.add_argument("--specs", nargs="+", default=None, help="spec numbers k (default: every spec of each game)")
    p.add_argument("--algorithms", nargs="+", default=None,
                   help=f"algorithms of {', '.join(ALGORITHMS)} (default: {','.join(DEFAULT_ALGORITHMS)})")
    p.add_argument("--runs", type=int, default=10, help="seeds per cell: 0 … runs−1 (default: 10)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default: 0)")
    p.add_argument("--timeout", type=float, default=20.0, help="wall-clock minutes per run (default: 20)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="runs in parallel (default: all cores)")
    p.add_argument("--backend", choices=("process", "ray"), default="process",
                   help="process: local processes, one per run (default); ray: a Ray cluster (the ray extra)")
    p.add_argument("--address", default=None, help="Ray cluster address (ray backend; default: a local cluster)")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--set", dest="overrides", action="append", metavar="ALG.KEY=VALUE",
                   help="override a setting for every run of one algorithm, e.g. maqrm.steps=100000 (repeatable)")
    p.add_argument("--rerun-errors", action="store_true", help="also rerun runs recorded as errors")
    p.add_argument("--tables-only", action="store_true", help="only (re)write OUT/tables.md from the records there")
    p.set_defaults(func=_cmd_bench)


def _status_line(task: Any, rec: dict[str, Any], done: int, total: int) -> str:
    status = rec.get("status")
    bits = [f"[{done}/{total}] {status:<14} {task.label}"]
    if rec.get("welfare") is not None:
        bits.append(f"welfare {rec['welfare']:.3f}")
    if rec.get("epsilon_min") is not None:
        bits.append(f"ε_min {rec['epsilon_min']:.3f}")
    if rec.get("samples") is not None:
        bits.append(f"{rec['samples'] / 1e6:.2f}M samples")
    if rec.get("wall_time") is not None:
        bits.append(f"{rec['wall_time']:.1f}s")
    if status == "error":
        bits.append(str(rec.get("message", "")).splitlines()[0][:120])
    return "  ".join(bits)


def _cmd_bench(args: argparse.Namespace) -> int:
    from .harness import grid
    from .tables import write_tables

    command = "marl-search " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else "marl-search bench"
    from .lifecycle import BenchLock, BenchLocked
    from .overrides import check_overrides

    pairs = all_scenarios()
    known = sorted({name for name, _ in pairs})
    names = _split(args.games, "--games") or known
    for name in names:
        if name not in known:
            raise CliError(f"unknown game {name!r}{did_you_mean(name, known)}; registered games: {', '.join(known)}")
    try:
        wanted = [ascii_int(k) for k in _split(args.specs, "--specs")] if args.specs is not None else None
    except ValueError:
        raise CliError(f"--specs expects spec numbers such as 1 2 3, got {' '.join(args.specs)!r}") from None
    cells = []
    for name in names:
        specs = sorted({k for n, k in pairs if n == name})
        chosen = [k for k in specs if wanted is None or k in wanted]
        if chosen:
            cells.append((name, chosen))
    if wanted is not None:
        unknown = sorted(set(wanted) - {k for _, ks in cells for k in ks})
        if unknown:
            have = "; ".join(f"{n} has {', '.join(str(k) for nn, k in pairs if nn == n)}" for n in names)
            raise CliError(f"--specs {' '.join(map(str, unknown))}: no such spec for {', '.join(names)} ({have})")
    algorithms = _split(args.algorithms, "--algorithms") or list(DEFAULT_ALGORITHMS)
    for alg in algorithms:
        if alg not in ALGORITHMS:
            raise CliError(f"unknown algorithm {alg!r}{did_you_mean(alg, ALGORITHMS)}; choose from {', '.join(ALGORITHMS)}")
    if args.runs < 1:
        raise CliError(f"--runs must be a positive integer, got {args.runs}")
    if args.first_seed < 0:
        raise CliError(f"--first-seed must be >= 0, got {args.first_seed}")
    if args.workers < 1:
        raise CliError(f"--workers must be a positive integer, got {args.workers}")
    if not 0 < args.timeout < float("inf"):
        raise CliError(f"--timeout must be a positive number of minutes, got {args.timeout:g}")
    overrides = _parse_overrides(args.overrides)
    check_overrides(overrides)
    check_output_dir(args.out)
    tasks = grid(cells, algorithms, args.runs, args.out, settings=overrides, first_seed=args.first_seed)
    if args.tables_only:
        path = write_tables(args.out, command=_previous_command(args.out) or command, tasks=tasks)
        print(f"tables written to {path}")
        return 0
    os.makedirs(args.out, exist_ok=True)
    for folder in sorted({str(t.path.parent) for t in tasks}):  # every record's folder, before any run
        check_output_dir(folder, flag="--out: the records' folder")
    try:
        lock = BenchLock(args.out).__enter__()
    except BenchLocked as exc:
        raise CliError(str(exc)) from None
    try:
        return _run_bench(args, tasks, cells, algorithms, command)
    finally:
        lock.__exit__(None, None, None)


def _run_bench(args: argparse.Namespace, tasks: list[Any], cells: list[Any], algorithms: list[str], command: str) -> int:
    from .harness import pending_tasks, run_grid
    from .lifecycle import Stopped
    from .tables import summarize, write_tables

    def on_corrupt(task: Any, problem: str) -> None:
        print(f"marl-search: corrupt record {task.path} ({problem}); running it again", file=sys.stderr)

    todo = pending_tasks(tasks, rerun_errors=args.rerun_errors, on_corrupt=on_corrupt)
    _record_command(args.out, command)
    if not args.quiet:
        print(f"{len(tasks)} runs in the grid, {len(tasks) - len(todo)} already finished in {args.out}/runs, "
              f"{len(todo)} to run on {args.workers} worker(s), timeout {args.timeout:g} min", flush=True)
    done = [0]
    stopped: str | None = None
    with output(args) as progress:

        def on_event(task: Any, rec: dict[str, Any]) -> None:
            done[0] += 1
            if not args.quiet:
                progress.write(_status_line(task, rec, done[0], len(todo)))
            progress("bench", done[0], len(todo))

        progress("bench", 0, len(todo))
        try:
            run_grid(
                tasks, workers=args.workers, timeout=args.timeout * 60.0, backend=args.backend, address=args.address,
                rerun_errors=args.rerun_errors, on_event=on_event, on_corrupt=None,
            )
        except Stopped as exc:
            stopped = signal.Signals(exc.signum).name
        except KeyboardInterrupt:
            stopped = "SIGINT"
        except Terminated:
            stopped = "SIGTERM"
    path = write_tables(args.out, command=_previous_command(args.out) or command, tasks=tasks)
    if stopped is not None:
        print(f"marl-search: interrupted ({stopped}): {done[0]} of {len(todo)} runs finished, the runs in flight were "
              f"stopped; tables of what finished written to {path}; rerun the same command to resume", file=sys.stderr)
        return EXIT_SIGINT if stopped == "SIGINT" else EXIT_SIGTERM
    # the result (printed with --quiet too)
    summary = summarize(args.out)
    print()
    print(f"{'game':<13} {'spec':<4} {'algorithm':<9} {'welfare':>14} {'ε_min':>14} {'runs':>6} {'samples(M)':>11}")
    for (game, k, alg), cell in sorted(summary.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2])):
        if (game, k) not in {(g, s) for g, ss in cells for s in ss} or alg not in algorithms:
            continue
        w, e, s = cell["welfare"], cell["epsilon_min"], cell["samples_millions"]
        print(f"{game:<13} φ{k:<3} {alg:<9} {_ms(w):>14} {_ms(e, 3):>14} {cell['terminated']:>3}/{cell['runs']:<2} {_ms(s):>11}")
    print(f"\ntables written to {path}")
    failed = pending_tasks(tasks, on_corrupt=None)  # nothing should be left
    errors = [t for t in tasks if _status(t) == "error"]
    if errors or failed:
        parts = ([f"{len(errors)} run(s) recorded as errors"] if errors else []) + (
            [f"{len(failed)} run(s) without a record"] if failed else [])
        print(f"marl-search: {' and '.join(parts)}, e.g. {(errors or failed)[0].path}; their messages say why "
              "(--rerun-errors retries errors)", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def _status(task: Any) -> str | None:
    from .harness import read_record

    rec = read_record(task.path)
    return None if rec is None else rec.get("status")


def _ms(ms: Any, digits: int = 2) -> str:
    return "–" if ms is None else f"{ms[0]:.{digits}f}±{ms[1]:.{digits}f}"


def _previous_command(out: str) -> str | None:
    try:
        with open(os.path.join(out, "bench_command.txt")) as fh:
            return fh.read().strip() or None
    except OSError:
        return None


def _record_command(out: str, command: str) -> None:
    """Keep the first command that filled this results folder (reruns resume it)."""
    path = os.path.join(out, "bench_command.txt")
    if not os.path.exists(path):
        with open(path, "w") as fh:
            fh.write(command + "\n")
