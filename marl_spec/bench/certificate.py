"""The certificate benchmark: ε̄ on every scenario, with fixed K and with adaptive estimation.

    python -m marl_spec.bench.certificate --out results

For every registered scenario and seed it runs HIGHNASHSEARCH twice through the harness (each run
in its own process with a wall-clock timeout, its record written atomically, finished runs never
rerun): ``high-nash`` (path candidates, the published K = 2000 per pair) and ``high-nash-planned``
(planned candidates, adaptive estimation with ``sample_budget="certify"``), into
``OUT/certificate/runs/``. Each record carries ε̄
(``marl_spec.certificate``), the samples, and ε_min of the returned policy, exact on the true
model unless that exceeds the harness' budget (then the thesis' learned evaluation, and the table
says so). It then writes ``OUT/certificate.json`` (every run's numbers) and ``OUT/certificate.md``:

- ε̄ and whether it certifies ε (PAC-certified at confidence 1 − p);
- soundness: ε̄ ≥ the exact ε_min, per run; a violation is printed and listed loudly;
- for runs not certified, the samples the bound would need by its own formula (``projection``).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..jsonio import write_json_atomic, write_text_atomic
from ..markov.budget import DEFAULT_MAX_STATES
from ..published import THESIS_FIGURES
from ..scenarios import all_scenarios
from .runner import EXACT_EVALUATION_BUDGET, RunTask

__all__ = ["ALGORITHMS", "COMMAND", "projection", "tables_section", "run_certificate_grid", "summarize", "write_outputs", "main"]

ALGORITHMS = ("high-nash", "high-nash-planned")
"""Fixed K = 2000 with path candidates (the published setting), and planned candidates with adaptive
estimation sampling until ε̄ ≤ ε (``sample_budget="certify"``)."""

SETTINGS: dict[str, dict[str, Any]] = {"high-nash-planned": {"sample_budget": "certify"}}
"""Keyword overrides per algorithm in this benchmark."""

COMMAND = "python -m marl_spec.bench.certificate --out results"
"""The command that produces ``results/certificate.md`` (quoted in it)."""

EPSILON = 0.05
"""The Nash factor of the published runs (§6.7), the ε every record is certified at."""


def tasks(out: str | os.PathLike[str], seeds: Sequence[int], scenarios: Sequence[tuple[str, int]] | None = None) -> list[RunTask]:
    """Every (scenario, algorithm, seed) run, seed-major (every scenario gets seed 0 first)."""
    pairs = list(scenarios) if scenarios is not None else all_scenarios()
    root = str(Path(out) / "certificate")
    return [
        RunTask(game=g, spec=int(k), algorithm=a, seed=int(s), out=root, settings=dict(SETTINGS.get(a, {})))
        for s in seeds for g, k in pairs for a in ALGORITHMS
    ]


def run_certificate_grid(
    out: str | os.PathLike[str], seeds: Sequence[int], *, timeout_minutes: float, workers: int = 1,
    scenarios: Sequence[tuple[str, int]] | None = None, quiet: bool = False,
) -> list[RunTask]:
    """Run every unfinished run (``harness.run_grid``), holding the lock of ``OUT/certificate``."""
    from .harness import run_grid
    from .lifecycle import BenchLock

    grid = tasks(out, seeds, scenarios)
    done = [0]

    def on_event(task: RunTask, rec: dict[str, Any]) -> None:
        done[0] += 1
        if quiet:
            return
        bits = [f"{rec.get('status'):<14} {task.label}"]
        for key, fmt in (("epsilon_bound", "ε̄ {:.3f}"), ("epsilon_min", "ε_min {:.4f}"), ("samples", "{:.2e} samples"), ("wall_time", "{:.0f}s")):
            if isinstance(rec.get(key), (int, float)):
                bits.append(fmt.format(rec[key]))
        print(f"[{done[0]}] " + "  ".join(bits), flush=True)
        if _violation(rec):
            print(f"SOUNDNESS VIOLATION: {task.label}: ε̄ = {rec['epsilon_bound']} < exact ε_min = {rec['epsilon_min']}", flush=True)

    with BenchLock(Path(out) / "certificate"):
        return run_grid(grid, workers=workers, timeout=timeout_minutes * 60.0, on_event=on_event)


def _violation(rec: dict[str, Any]) -> bool:
    eb, em = rec.get("epsilon_bound"), rec.get("epsilon_min")
    return rec.get("epsilon_min_method") == "exact" and eb is not None and em is not None and eb < em - 1e-9


def projection(rec: dict[str, Any], epsilon: float = EPSILON) -> dict[str, Any] | None:
    """The samples the bound would need to reach ``epsilon``, by its own formula (None when certified):
    ``certificate.forecast.forecast_samples`` applied to the record."""
    from ..certificate.forecast import forecast_samples
    from ..search.estimation.rule import AdaptiveRule

    cert = rec.get("certificate")
    eb = rec.get("epsilon_bound")
    if not cert or eb is None or eb <= epsilon or not cert.get("pairs"):
        return None
    adaptive = bool(rec.get("stats", {}).get("adaptive_estimation"))
    joint = int(rec.get("stats", {}).get("joint_actions") or 1)
    max_pairs = int(rec.get("settings", {}).get("max_states") or DEFAULT_MAX_STATES) * joint
    f = forecast_samples(
        float(eb), heldout_samples=int(cert["heldout_samples"]), pairs=int(cert["pairs"]), p=float(cert["p"]),
        max_pairs=max_pairs, levels=len(AdaptiveRule().levels) if adaptive else 1, epsilon=epsilon,
    )
    if f is None:
        return None
    out: dict[str, Any] = {"alpha": f.alpha, "heldout_per_pair": f.heldout_per_pair, "width": f.width, "pairs": f.pairs}
    if f.loose_cells is None:
        out.update(per_pair_rest=None, per_pair_sqrt=None, total_rest=None, total_sqrt=None,
                   note="ε̄ = 1: nothing to scale from")
        return out
    out.update(loose_cells=f.loose_cells, per_pair_rest=f.per_pair_rest, per_pair_sqrt=f.per_pair_sqrt,
               total_rest=f.total_rest, total_sqrt=f.total_sqrt)
    return out


def _row(task: RunTask, rec: dict[str, Any] | None) -> dict[str, Any]:
    row: dict[str, Any] = {"game": task.game, "spec": task.spec, "algorithm": task.algorithm, "seed": task.seed}
    if rec is None:
        return {**row, "status": "missing"}
    eb = rec.get("epsilon_bound")
    row.update(
        status=rec.get("status"), epsilon_bound=eb, certified=eb is not None and eb <= EPSILON + 1e-12,
        samples=rec.get("samples"), epsilon_min=rec.get("epsilon_min"), epsilon_min_method=rec.get("epsilon_min_method"),
        evaluation_note=rec.get("evaluation_note"), welfare=rec.get("welfare"), verdict=rec.get("verdict"),
        wall_time=rec.get("wall_time"), certificate=rec.get("certificate"),
        sound=None if rec.get("epsilon_min_method") != "exact" or eb is None or rec.get("epsilon_min") is None else not _violation(rec),
        projection=projection(rec),
        rounds=len(rec.get("stats", {}).get("adaptive_estimation") or []) or None,
    )
    return row


def summarize(out: str | os.PathLike[str], seeds: Sequence[int], scenarios: Sequence[tuple[str, int]] | None = None) -> list[dict[str, Any]]:
    """One row per run of the grid (finished or not), from the records in ``OUT/certificate/runs``."""
    from .harness import read_record

    return [_row(t, read_record(t.path)) for t in tasks(out, seeds, scenarios)]


def _fmt(x: Any, spec: str = ".3f") -> str:
    return "–" if x is None else format(x, spec)


def _millions(x: Any) -> str:
    return "–" if x is None else (f"{x / 1e6:.2f}" if x < 1e11 else f"{x:.1e}")


def _thesis_samples(game: str, k: int) -> float | None:
    fig = THESIS_FIGURES.get(game, {}).get(k, {}).get("high-nash")
    return None if fig is None else fig.samples_millions * 1e6


def _by_scenario(done: list[dict[str, Any]]) -> list[str]:
    """One line per scenario: both settings side by side."""
    import statistics

    lines = []
    order = list(dict.fromkeys((r["game"], r["spec"]) for r in done))
    for game, k in order:
        cells: list[str] = []
        eps_exact: list[float] = []
        needs: list[str] = []
        for alg in ALGORITHMS:
            rs = [r for r in done if (r["game"], r["spec"], r["algorithm"]) == (game, k, alg)]
            bounds = [r["epsilon_bound"] for r in rs if r.get("epsilon_bound") is not None]
            samples = [r["samples"] for r in rs if r.get("samples") is not None]
            eps_exact += [r["epsilon_min"] for r in rs if r.get("epsilon_min_method") == "exact" and r.get("epsilon_min") is not None]
            other = sorted({r["status"] for r in rs if r.get("epsilon_bound") is None})
            if bounds:
                text = f"{statistics.mean(bounds):.3f}" + (f" ({min(bounds):.3f}-{max(bounds):.3f})" if len(bounds) > 1 else "")
            else:
                text = "–"
            if other:
                text += f" [{', '.join(other)}: {sum(r.get('epsilon_bound') is None for r in rs)}]"
            cells += [text, f"{sum(bool(r.get('certified')) for r in rs)}/{len(rs)}",
                      _millions(statistics.mean(samples)) if samples else "–"]
            proj = [r["projection"]["total_rest"] for r in rs if r.get("projection") and r["projection"].get("total_rest")]
            needs.append(_millions(max(proj)) if proj else "–")
            if alg == ALGORITHMS[-1]:
                thesis = _thesis_samples(game, k)
                cells.append("–" if thesis is None or not samples else f"{statistics.mean(samples) / thesis:.2f}")
        cells.append(f"{max(eps_exact):.4f}" if eps_exact else "–")
        cells.append(" · ".join(needs))
        lines.append(f"| {game} φ{k} | " + " | ".join(cells) + " |")
    return lines


BY_SCENARIO_HEADER = [
    "| scenario | ε̄ K = 2000 (paths) | certified | samples (M) | ε̄ adaptive (planned) | certified | samples (M) | × thesis | max exact ε_min | needs (M), K = 2000 · adaptive |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def tables_section(out: str | os.PathLike[str]) -> list[str]:
    """The by-scenario table of ``OUT/certificate.json`` as a section of ``results/tables.md``
    (empty when the certificate benchmark has not been run into ``out``)."""
    import json

    try:
        data = json.loads((Path(out) / "certificate.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    done = [r for r in data.get("runs", []) if r.get("status") != "missing"]
    if not done:
        return []
    checked = [r for r in done if r.get("epsilon_bound") is not None and r.get("sound") is not None]  # as ``markdown``
    bad = [r for r in checked if r["sound"] is False]
    return [
        "## The certificate ε̄ (every scenario)", "",
        f"From `results/certificate.md` (`{data.get('command', COMMAND)}`; {len(done)} of "
        f"{len(data.get('runs', []))} runs recorded): ε̄, an upper bound on the real game's ε_min that holds with "
        "probability ≥ 0.95 from the search's own samples, at the published K = 2000 (path candidates) and with "
        "adaptive estimation sampling until ε̄ ≤ ε = 0.05 (planned candidates, `sample_budget=\"certify\"`); "
        f"soundness: {len(checked) - len(bad)} of {len(checked)} runs have ε̄ ≥ their exact ε_min.", "",
        *BY_SCENARIO_HEADER, *_by_scenario(done), "",
    ]


def markdown(rows: list[dict[str, Any]], seeds: Sequence[int], command: str) -> str:
    """``certificate.md``: the command, the soundness summary, one table row per run."""
    done = [r for r in rows if r["status"] not in ("missing",)]
    with_bound = [r for r in done if r.get("epsilon_bound") is not None]
    exact = [r for r in with_bound if r.get("sound") is not None]
    violations = [r for r in exact if r["sound"] is False]
    lines = [
        "# The certificate ε̄ on every scenario",
        "",
        "Produced by:",
        "",
        "```",
        command,
        "```",
        "",
        f"Runs recorded: {len(done)} of {len(rows)} (seeds {', '.join(map(str, seeds))}; rerun the command to resume: "
        "finished runs are kept). Records: `certificate/runs/<game>/phi<k>/<algorithm>/seed<s>.json`.",
        "",
        "ε̄ is an upper bound on the real game's ε_min of the returned policy π ⋈ τ that holds with probability "
        "≥ 1 − p (p = 0.05) over the search's own samples (`marl_spec.certificate`); *certified* = ε̄ ≤ ε = 0.05 "
        "(PAC-certified). *high-nash*: path candidates with the published K = 2000 samples per (state, joint action); "
        "*high-nash-planned*: planned candidates (the default) with adaptive estimation sampling until ε̄ ≤ ε or its budget is spent (`sample_budget=\"certify\"`). "
        "*samples*: every simulator step of the search, in millions; *× thesis*: samples over the thesis' "
        "HIGHNASHSEARCH samples for the scenario (Tables 6.1-6.3). *ε_min*: exact on the true model "
        f"(`exact`), or the thesis' learned evaluation where the exact one exceeded {EXACT_EVALUATION_BUDGET:.0f} s "
        "(`learned`: no soundness check then).",
        "",
        f"**Soundness: {len(exact)} runs with ε̄ and an exact ε_min, "
        + (f"{len(violations)} VIOLATION(S) of ε̄ ≥ ε_min: "
           + "; ".join(f"{r['game']} φ{r['spec']} {r['algorithm']} seed {r['seed']} (ε̄ {r['epsilon_bound']:.4f} < ε_min "
                       f"{r['epsilon_min']:.4f})" for r in violations)
           if violations else "no violation: ε̄ ≥ exact ε_min in every one") + ".**",
        "",
        "*needs (M)*, for runs not certified: the BFS-ESTIMATE samples the bound would need by its own formula, "
        "spread like the run's held-out draws over the pairs it estimated (uniformly for K = 2000; for adaptive runs the "
        "mean per pair) — first if ε̄ is made of zero-count rest cells (width 1 − α^{1/n}, "
        "α = p / (2 · max_pairs) / |levels| / 4), then if it shrinks like 1/√n "
        "(`marl_spec.bench.certificate.projection`; a projection, not a measurement).",
        "",
        "By scenario (over the seeds recorded; ε̄ as mean and range; *needs*: the largest rest-cell projection):",
        "",
        *BY_SCENARIO_HEADER,
        *_by_scenario(done),
        "",
        "Every run:",
        "",
        "| scenario | algorithm | seed | status | ε̄ | certified | samples (M) | × thesis | ε_min | by | ε̄ ≥ ε_min | needs (M): rest · 1/√n |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in done:
        thesis = _thesis_samples(r["game"], r["spec"])
        ratio = "–" if thesis is None or r.get("samples") is None else f"{r['samples'] / thesis:.2f}"
        proj = r.get("projection")
        needs = "–" if proj is None or proj.get("total_rest") is None else f"{_millions(proj['total_rest'])} · {_millions(proj['total_sqrt'])}"
        if proj is not None and proj.get("total_rest") is None:
            needs = "ε̄ = 1"
        sound = {None: "–", True: "yes", False: "**NO**"}[r.get("sound")]
        status = r["status"] if r["status"] != "ok" else "ok" + (f", {r['rounds']} rounds" if r.get("rounds") else "")
        lines.append(
            f"| {r['game']} φ{r['spec']} | {r['algorithm']} | {r['seed']} | {status} | {_fmt(r.get('epsilon_bound'))} | "
            f"{'**yes**' if r.get('certified') else ('no' if r.get('epsilon_bound') is not None else '–')} | "
            f"{_millions(r.get('samples'))} | {ratio} | {_fmt(r.get('epsilon_min'), '.4f')} | {r.get('epsilon_min_method') or '–'} | "
            f"{sound} | {needs} |"
        )
    missing = [r for r in rows if r["status"] == "missing"]
    if missing:
        lines += ["", f"Not run yet ({len(missing)}): " + "; ".join(
            f"{r['game']} φ{r['spec']} {r['algorithm']} seed {r['seed']}" for r in missing) + "."]
    certified = {(r["game"], r["spec"], r["algorithm"]) for r in with_bound if r["certified"]}
    lines += ["", "Scenarios certified at ε = 0.05 (in at least one seed):", ""]
    for alg in ALGORITHMS:
        names = sorted({f"{g} φ{k}" for g, k, a in certified if a == alg})
        lines.append(f"- {alg}: {', '.join(names) if names else 'none'}")
    return "\n".join(lines) + "\n"


def write_outputs(out: str | os.PathLike[str], seeds: Sequence[int], scenarios: Sequence[tuple[str, int]] | None = None,
                  command: str = COMMAND) -> tuple[Path, Path]:
    """``OUT/certificate.json`` and ``OUT/certificate.md`` from the records, both atomically."""
    rows = summarize(out, seeds, scenarios)
    json_path = write_json_atomic(Path(out) / "certificate.json", {"command": command, "epsilon": EPSILON, "seeds": list(seeds), "runs": rows})
    md_path = write_text_atomic(Path(out) / "certificate.md", markdown(rows, seeds, command))
    return Path(json_path), md_path


def _previous_command(out: str) -> str | None:
    """The command recorded in an existing ``OUT/certificate.json`` (``--tables-only`` keeps it)."""
    import json

    try:
        return str(json.loads((Path(out) / "certificate.json").read_text(encoding="utf-8"))["command"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m marl_spec.bench.certificate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results", help="results folder (default: results)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 … N−1 per scenario and algorithm (default: 3)")
    parser.add_argument("--timeout", type=float, default=20.0, help="wall-clock minutes per run (default: 20)")
    parser.add_argument("--workers", type=int, default=1, help="runs in parallel (default: 1)")
    parser.add_argument("--games", nargs="+", default=None, help="only these games (default: all)")
    parser.add_argument("--tables-only", action="store_true", help="only rewrite certificate.md/.json from the records")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.workers < 1 or not args.timeout > 0:
        parser.error("--seeds and --workers must be >= 1, --timeout > 0")
    known = all_scenarios()
    # the runs (and rows) go in the order of --games, so cheap games can be run first
    pairs = known if args.games is None else [(g, k) for name in args.games for g, k in known if g == name]
    if not pairs:
        parser.error(f"no scenario of {args.games}")
    seeds = list(range(args.seeds))
    command = " ".join(["python -m marl_spec.bench.certificate", *(argv if argv is not None else sys.argv[1:])])
    if args.tables_only:
        command = _previous_command(args.out) or command
    stopped = None
    if not args.tables_only:
        from .lifecycle import BenchLocked, Stopped

        try:
            run_certificate_grid(args.out, seeds, timeout_minutes=args.timeout, workers=args.workers, scenarios=pairs)
        except BenchLocked as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except (Stopped, KeyboardInterrupt) as exc:
            stopped = getattr(exc, "signum", 2)
    paths = write_outputs(args.out, seeds, pairs, command=command)
    if stopped is not None:
        print(f"interrupted: the runs in flight were stopped; {paths[1]} shows what finished; rerun the same command to resume",
              file=sys.stderr)
        return 128 + int(stopped)
    rows = summarize(args.out, seeds, pairs)
    bad = [r for r in rows if r.get("sound") is False]
    for r in bad:
        print(f"SOUNDNESS VIOLATION: {r['game']} φ{r['spec']} {r['algorithm']} seed {r['seed']}: "
              f"ε̄ = {r['epsilon_bound']} < exact ε_min = {r['epsilon_min']}", file=sys.stderr)
    print(f"written: {paths[0]}, {paths[1]}")
    return 1 if bad else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
