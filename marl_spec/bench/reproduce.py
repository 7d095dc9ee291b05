"""Rerun stored cells of the grid with the current code and say, field by field, what changed.

A change meant to be behaviour-neutral (a faster inner loop, a refactor) must give every stored
record again, seed for seed. For each (game, φk, algorithm, seed) record under ``RESULTS/runs``
(filtered by the options), this reruns the cell in this process with the record's own settings and
variant, exactly as the harness would (``runner.run_task``, nothing written), and compares the
fields that describe the result: status, exact welfare and ε_min, samples, scores and the
algorithm's own welfare estimate. Wall and CPU times are printed, never compared. Run as::

    python -m marl_spec.bench.reproduce RESULTS [--algorithms nvi ...] [--games gridworld ...] [--seeds 0 1 2]

One JSON line per cell; the exit status is 1 when some cell differs or some record cannot be
read (its line names the problem). Where records are meant to
change in distribution only (reordered random draws), use ``marl_spec.bench.compare`` instead.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from .records import inspect_record
from .runner import RunTask, run_task

__all__ = ["FIELDS", "differences", "main", "reproduce"]

FIELDS = ("status", "welfare", "epsilon_min", "samples", "scores", "welfare_estimate")
"""The record fields that must come out the same."""


def differences(old: dict[str, Any], new: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """``{field: (stored, rerun)}`` for every field of ``FIELDS`` whose values differ."""
    return {key: (old.get(key), new.get(key)) for key in FIELDS if old.get(key) != new.get(key)}


def _stored(results: Path, algorithms: Sequence[str] | None, games: Sequence[str] | None,
            seeds: Sequence[int] | None) -> Iterator[tuple[Path, dict[str, Any] | None, str | None]]:
    """(path, record, problem) per stored record the filters keep (read from the path
    runs/GAME/phiK/ALGORITHM/seedN.json, so that an unreadable record is filtered like the others)."""
    for path in sorted((results / "runs").glob("*/phi*/*/seed*.json")):
        game, _, algorithm, seed = path.relative_to(results / "runs").with_suffix("").parts
        if algorithms and algorithm not in algorithms:
            continue
        if games and game not in games:
            continue
        if seeds is not None and seed.removeprefix("seed").isdigit() and int(seed.removeprefix("seed")) not in seeds:
            continue
        record, problem = inspect_record(path)
        yield path, record, problem


def reproduce(results: Path, *, algorithms: Sequence[str] | None = None, games: Sequence[str] | None = None,
              seeds: Sequence[int] | None = None) -> Iterator[dict[str, Any]]:
    """Per stored record (in path order): the cell, whether the rerun is identical, the differences
    and both wall times. A record that cannot be read is reported (``problem``), never identical."""
    for path, old, problem in _stored(results, algorithms, games, seeds):
        if old is None:
            yield {"cell": str(path.relative_to(results / "runs").with_suffix("")), "record": str(path),
                   "identical": False, "differences": {}, "problem": problem or "unreadable"}
            continue
        task = RunTask(old["game"], int(old["spec"]), old["algorithm"], int(old["seed"]), str(results),
                       settings=dict(old.get("settings") or {}), variant=old.get("variant"))
        new = run_task(task, write=False)
        diff = differences(old, new)
        yield {"cell": task.label, "record": str(path), "identical": not diff, "differences": diff,
               "wall_stored": old.get("wall_time"), "wall_now": new.get("wall_time")}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marl_spec.bench.reproduce", description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="a results folder (its runs/ subfolder is read)")
    parser.add_argument("--algorithms", nargs="+", default=None)
    parser.add_argument("--games", nargs="+", default=None)
    parser.add_argument("--seeds", nargs="+", type=int, default=None)
    args = parser.parse_args(argv)
    differ = 0
    for line in reproduce(args.results, algorithms=args.algorithms, games=args.games, seeds=args.seeds):
        differ += not line["identical"]
        print(json.dumps(line, default=str), flush=True)
    return 1 if differ else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
