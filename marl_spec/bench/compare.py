"""Two result folders of the same grid, compared cell by cell over their seeds.

When a change reorders the random draws of an algorithm (same process, different stream), its
records change seed by seed; what must not change is their distribution. For every (game, φk,
algorithm) present in both folders this prints, over the seeds found in both, the mean and
standard deviation of the exact welfare, ε_min and the samples, the runs that found an
equilibrium, and two-sided p-values: Welch's t-test for welfare and samples, the Mann-Whitney U
test for ε_min (a skewed quantity, mostly near 0). Run as::

    python -m marl_spec.bench.compare BEFORE AFTER [--algorithms high-nash ...]
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["compare_folders", "main"]

_FIELDS = ("welfare", "epsilon_min", "samples")


def _records(folder: Path) -> dict[tuple[str, int, str], dict[int, dict[str, Any]]]:
    cells: dict[tuple[str, int, str], dict[int, dict[str, Any]]] = {}
    for path in sorted((folder / "runs").glob("*/phi*/*/seed*.json")):
        rec = json.loads(path.read_text())
        cells.setdefault((rec["game"], int(rec["spec"]), rec["algorithm"]), {})[int(rec["seed"])] = rec
    return cells


def _mean_sd(values: Sequence[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return mean, sd


def _p_value(field: str, a: Sequence[float], b: Sequence[float]) -> float:
    from scipy import stats

    if len(a) < 2 or len(b) < 2 or (len(set(a)) == 1 and set(a) == set(b)):
        return 1.0
    if field == "epsilon_min":
        return float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def _fmt(field: str, mean: float, sd: float) -> str:
    if field == "samples":
        return f"{mean / 1e6:.3f} ± {sd / 1e6:.3f} M"
    if field == "epsilon_min":
        return f"{mean:.2e} ± {sd:.1e}"
    return f"{mean:.4f} ± {sd:.4f}"


def compare_folders(before: Path, after: Path, algorithms: Sequence[str] | None = None) -> str:
    """The comparison as a Markdown table (one row per cell and quantity)."""
    old, new = _records(before), _records(after)
    lines = [
        "| cell | seeds | found (before / after) | quantity | before | after | p |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for cell in sorted(set(old) & set(new)):
        if algorithms and cell[2] not in algorithms:
            continue
        seeds = sorted(set(old[cell]) & set(new[cell]))
        if not seeds:
            continue
        a = [old[cell][s] for s in seeds]
        b = [new[cell][s] for s in seeds]
        found = f"{sum(r['status'] == 'ok' for r in a)} / {sum(r['status'] == 'ok' for r in b)}"
        label = f"{cell[0]} φ{cell[1]} {cell[2]}"
        for field in _FIELDS:
            va = [float(r[field]) for r in a if r.get(field) is not None]
            vb = [float(r[field]) for r in b if r.get(field) is not None]
            if not va or not vb:
                continue
            p = _p_value(field, va, vb)
            lines.append(f"| {label} | {len(seeds)} | {found} | {field} | {_fmt(field, *_mean_sd(va))} | "
                         f"{_fmt(field, *_mean_sd(vb))} | {p:.2f} |")
            label, found = "", ""
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m marl_spec.bench.compare BEFORE AFTER``: print the comparison."""
    parser = argparse.ArgumentParser(prog="python -m marl_spec.bench.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="results folder of the first code version")
    parser.add_argument("after", type=Path, help="results folder of the second")
    parser.add_argument("--algorithms", nargs="+", default=None, help="only these algorithms")
    args = parser.parse_args(argv)
    for folder in (args.before, args.after):
        if not (folder / "runs").is_dir():
            parser.error(f"{folder} has no runs/ folder (a `marl-search bench --out` folder is expected)")
    print(compare_folders(args.before, args.after, args.algorithms))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
