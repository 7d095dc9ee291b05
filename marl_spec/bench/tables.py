"""``results/tables.md``: Tables 6.1-6.3 from the run records, the thesis' figures beside ours.

Per game, one row per (spec, algorithm): welfare avg ± std and ε_min avg ± std over the runs
that terminated ("ok"; welfare and ε_min of the returned policy, exact on the true model
where the game has one), the certificate's ε̄ and how many runs it PAC-certified, runs terminated
of runs recorded, samples (millions, mean), wall time (s, mean) — and the thesis' welfare, ε_min,
runs terminated and samples for the cell.
"""

from __future__ import annotations

import logging
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..jsonio import write_json_atomic, write_text_atomic
from ..published import ALGORITHMS, THESIS_FIGURES, ThesisFigure
from .records import inspect_record

logger = logging.getLogger(__name__)

__all__ = ["summarize", "render_tables", "write_tables", "GAME_TITLES"]

GAME_TITLES = {"single-lane": "Single Lane (Table 6.1)", "intersection": "Intersection (Table 6.2)", "gridworld": "Gridworld (Table 6.3)"}
GAME_ORDER = ("single-lane", "intersection", "gridworld")


def _records(results_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The sound run records; a corrupt one is skipped with a warning naming its file."""
    out = []
    for path in sorted(Path(results_dir).glob("runs/*/phi*/*/seed*.json")):
        data, problem = inspect_record(path)
        if problem is not None:
            logger.warning("skipping corrupt record %s: %s", path, problem)
        elif data is not None:
            out.append(data)
    return out


def _certified_verdict(verdict: Any) -> bool:
    """Whether a run's verdict stands behind its policy: "PAC-certified" (ε̄ ≤ ε from samples), or an
    exact ε-Nash equilibrium (exact mode, on the true model)."""
    text = str(verdict or "")
    return text == "PAC-certified" or text.startswith("exact ε-Nash equilibrium")


def _mean_std(values: Sequence[float]) -> tuple[float, float] | None:
    if not values:
        return None
    m = sum(values) / len(values)
    var = sum((v - m) ** 2 for v in values) / len(values)
    return m, math.sqrt(var)


def summarize(results_dir: str | os.PathLike[str]) -> dict[tuple[str, int, str], dict[str, Any]]:
    """(game, spec, algorithm) → aggregate figures over that cell's run records."""
    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = defaultdict(list)
    for rec in _records(results_dir):
        cells[(str(rec["game"]), int(rec["spec"]), str(rec["algorithm"]))].append(rec)
    out = {}
    for key, recs in cells.items():
        ok = [r for r in recs if r.get("status") == "ok" and r.get("welfare") is not None]
        statuses: dict[str, int] = defaultdict(int)
        for r in recs:
            statuses[str(r.get("status"))] += 1
        eps = [float(r["epsilon_min"]) for r in ok if r.get("epsilon_min") is not None]
        method_counts: dict[str, int] = defaultdict(int)
        for r in ok:
            if r.get("epsilon_min_method"):
                method_counts[str(r["epsilon_min_method"])] += 1
        finished = [r for r in recs if r.get("status") in ("ok", "no-equilibrium")]
        bounds = [float(r["epsilon_bound"]) for r in ok if r.get("epsilon_bound") is not None]
        out[key] = {
            "epsilon_bound": _mean_std(bounds),
            "epsilon_bound_max": max(bounds) if bounds else None,
            "certified": sum(1 for r in ok if _certified_verdict(r.get("verdict"))) if bounds else None,
            "runs": len(recs),
            "terminated": len(finished),
            "ok": len(ok),
            "statuses": dict(statuses),
            "welfare": _mean_std([float(r["welfare"]) for r in ok]),
            "epsilon_min": _mean_std(eps),
            "epsilon_min_method": (
                next(iter(method_counts)) if len(method_counts) == 1
                else ", ".join(f"{n} {m}" for m, n in sorted(method_counts.items()))
            ) if method_counts else None,
            "samples_millions": _mean_std([r["samples"] / 1e6 for r in finished if r.get("samples") is not None]),
            "wall_time": _mean_std([float(r["wall_time"]) for r in finished if r.get("wall_time") is not None]),
            "algorithm_time": _mean_std([
                float(r.get("algorithm_wall_time", r.get("wall_time")))
                for r in finished if r.get("algorithm_wall_time", r.get("wall_time")) is not None
            ]),
            "evaluation_time": _mean_std([float(r["evaluation_time"]) for r in ok if r.get("evaluation_time") is not None]),
            "samples_by_phase_millions": _phase_means(finished),
            "cpu_time": _mean_std([float(r["cpu_time"]) for r in finished if r.get("cpu_time") is not None]),
            "planner_time": _mean_std([
                float(r["stats"]["planner_seconds"]) for r in finished
                if isinstance(r.get("stats"), Mapping) and r["stats"].get("planner_seconds") is not None
            ]),
        }
    return out


def _phase_means(records: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Mean simulator steps (millions) per phase over the records that report phases."""
    phases = [r["samples_by_phase"] for r in records if isinstance(r.get("samples_by_phase"), Mapping)]
    names = sorted({k for p in phases for k in p if k != "total"})
    return {k: sum(float(p.get(k, 0)) for p in phases) / len(phases) / 1e6 for k in names} if phases else {}


def _phase_table(summary: Mapping[tuple[str, int, str], Mapping[str, Any]], game: str, thesis: Any) -> list[str]:
    """HIGHNASHSEARCH's samples by phase, with the total the thesis counted (no welfare rollouts)."""
    keys = sorted(k for k in summary if k[0] == game and k[2] == "high-nash" and summary[k]["samples_by_phase_millions"])
    if not keys:
        return []
    lines = [
        "HIGHNASHSEARCH samples by phase (M, mean): edge learning and edge-success rollouts (*enumeration*),",
        "BFS-ESTIMATE (*estimation*), welfare-estimate rollouts of the candidates (*rollouts*); *without rollouts*",
        "is what the thesis' samples column counted.",
        "",
        "| spec | enumeration | estimation | rollouts | without rollouts | thesis |",
        "|---|---|---|---|---|---|",
    ]
    for key in keys:
        ph = summary[key]["samples_by_phase_millions"]
        fig = thesis.get(game, {}).get(key[1], {}).get(key[2]) if isinstance(thesis, Mapping) else None
        lines.append(
            f"| φ{key[1]} | {ph.get('enumeration', 0.0):.2f} | {ph.get('estimation', 0.0):.2f} | {ph.get('evaluation', 0.0):.2f} | "
            f"{ph.get('enumeration', 0.0) + ph.get('estimation', 0.0):.2f} | "
            f"{f'{fig.samples_millions:.2f}' if fig is not None and fig != 'missing' else '–'} |"
        )
    return ["", *lines]


def _planned_table(summary: Mapping[tuple[str, int, str], Mapping[str, Any]], game: str, thesis: Any) -> list[str]:
    """HIGHNASHSEARCH with planned candidates against the thesis' HIGHNASHSEARCH: samples and their ratio,
    and the planner's share of the algorithm's time."""
    keys = sorted(k for k in summary if k[0] == game and k[2] == "high-nash-planned")
    if not keys:
        return []
    lines = [
        "HIGHNASHSEARCH with planned candidates (*high-nash-planned*, not in the thesis): its samples (all",
        "BFS-ESTIMATE, adaptive) against the thesis' HIGHNASHSEARCH samples, and the planner's share of its time.",
        "",
        "| spec | samples (M) | thesis high-nash (M) | ratio | planner (s) | algorithm (s) |",
        "|---|---|---|---|---|---|",
    ]
    for key in keys:
        cell = summary[key]
        fig = thesis.get(game, {}).get(key[1], {}).get("high-nash") if isinstance(thesis, Mapping) else None
        ours = cell["samples_millions"]
        ratio = f"{ours[0] / fig.samples_millions:.3f}" if ours is not None and isinstance(fig, ThesisFigure) else "–"
        theirs = f"{fig.samples_millions:.2f}" if isinstance(fig, ThesisFigure) else "–"
        lines.append(
            f"| φ{key[1]} | {_fmt(ours)} | {theirs} | {ratio} | {_fmt(cell.get('planner_time'), 1)} | "
            f"{_fmt(cell.get('algorithm_time'), 1)} |"
        )
    return ["", *lines]


def _certified(cell: Mapping[str, Any]) -> str:
    """PAC-certified runs (ε̄ ≤ ε) of the runs that returned a policy, or – without certificates."""
    return "–" if cell.get("certified") is None else f"{cell['certified']}/{cell['ok']}"


def _fmt(ms: tuple[float, float] | None, digits: int = 2) -> str:
    if ms is None:
        return "–"
    m, s = ms
    return f"{m:.{digits}f} ± {s:.{digits}f}" if s >= 0.5 * 10 ** (-digits) else f"{m:.{digits}f}"


def render_tables(
    summary: Mapping[tuple[str, int, str], Mapping[str, Any]], *, command: str = "", thesis: Any = None,
    expected_runs: int | None = None,
) -> str:
    """The markdown of ``results/tables.md`` (``expected_runs``: the grid's size, to say how complete it is)."""
    if thesis is None:
        thesis = THESIS_FIGURES
    lines = ["# Tables 6.1-6.3, reproduced", ""]
    if command:
        lines += ["Produced by:", "", "```", command, "```", ""]
    recorded = sum(int(c["runs"]) for c in summary.values())
    if expected_runs:
        state = "complete" if recorded >= expected_runs else "in progress: rerun the command to resume it"
        lines += [f"Runs recorded: {recorded} of {expected_runs} ({state}).", ""]
    lines += [
        "Each cell: ours | thesis. *welfare* and *ε_min* are averaged over the runs that returned a policy",
        "(exact evaluation on the true model: `ε_min` = max_i J_i(π₋ᵢ, br_i) − J_i(π); where the exact evaluation",
        "exceeded 300 s the learned one was used — *ε_min by* says which); *runs* = runs terminated",
        "(returned a policy or reported that none was found) of runs recorded; *samples* = simulator steps of the",
        "algorithm in millions (ours count every step: Q-learning, edge-success and welfare rollouts, BFS-ESTIMATE;",
        "the thesis left welfare rollouts out); *time* = mean wall-clock seconds of the algorithm per run; *eval* =",
        "mean seconds of the evaluation that produced welfare and ε_min (not part of the algorithm); *ε̄* = the",
        "certificate's upper bound on ε_min from the samples alone (mean over the runs that returned a policy);",
        "*certified* = runs whose verdict is PAC-certified (ε̄ ≤ ε), or an exact ε-Nash equilibrium (high-nash-exact,",
        "on the true model, ε̄ = the exact ε_min), of those runs.",
        "A thesis cell `timeout` ran past its 24 h limit.",
        "",
        "Plots of the same records (welfare, ε_min and samples per spec and algorithm beside the thesis' figures):",
        "`marl-search plot results --out results/plots` → `plots/<game>.png` / `.svg`.",
        "",
    ]
    games = [g for g in GAME_ORDER if any(k[0] == g for k in summary)] + sorted({k[0] for k in summary} - set(GAME_ORDER))
    for game in games:
        lines += [f"## {GAME_TITLES.get(game, game)}", ""]
        lines += [
            "| spec | algorithm | welfare | thesis | ε_min | thesis | ε_min by | ε̄ | certified | runs | thesis | samples (M) | thesis | time (s) | eval (s) | statuses |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        keys = sorted((k for k in summary if k[0] == game), key=lambda k: (k[1], _alg_order(k[2])))
        for key in keys:
            cell = summary[key]
            fig = thesis.get(game, {}).get(key[1], {}).get(key[2], "missing") if isinstance(thesis, Mapping) else "missing"
            if fig is None:
                tw = te = tr = ts = "timeout"
            elif fig == "missing":
                tw = te = tr = ts = "–"
            else:
                tw = f"{fig.welfare:.2f}" + (f" ± {fig.welfare_std:.2f}" if fig.welfare_std else "")
                te, tr, ts = f"{fig.epsilon_min:.2f}", f"{fig.runs_terminated}/10", f"{fig.samples_millions:.2f}"
            statuses = ", ".join(f"{n} {s}" for s, n in sorted(cell["statuses"].items()))
            lines.append(
                f"| φ{key[1]} | {key[2]} | {_fmt(cell['welfare'])} | {tw} | {_fmt(cell['epsilon_min'], 3)} | {te} | "
                f"{cell['epsilon_min_method'] or '–'} | {_fmt(cell.get('epsilon_bound'), 3)} | {_certified(cell)} | "
                f"{cell['terminated']}/{cell['runs']} | {tr} | {_fmt(cell['samples_millions'])} | {ts} | "
                f"{_fmt(cell['algorithm_time'], 1)} | {_fmt(cell['evaluation_time'], 1)} | {statuses} |"
            )
        lines += _phase_table(summary, game, thesis)
        lines += _planned_table(summary, game, thesis)
        lines.append("")
    return "\n".join(lines)


def _alg_order(name: str) -> tuple[int, str]:
    return (ALGORITHMS.index(name) if name in ALGORITHMS else len(ALGORITHMS), name)


def write_tables(
    results_dir: str | os.PathLike[str], *, command: str = "", out: str | os.PathLike[str] | None = None,
    expected_runs: int | None = None, tasks: Sequence[Any] | None = None,
) -> Path:
    """Write ``<results_dir>/tables.md`` (and ``summary.json``) from the run records; returns the .md path.

    ``tasks`` (the grid just run) sizes the whole folder's grid: every cell recorded there or in
    ``tasks`` is expected to hold as many runs as the grid gives a cell (or as it holds already), so
    a partial grid run into a folder of full cells does not read as "640 of 50"."""
    summary = summarize(results_dir)
    if tasks is not None:
        per_cell: dict[tuple[str, int, str], int] = {}
        for t in tasks:
            key = (t.game, int(t.spec), t.algorithm)
            per_cell[key] = per_cell.get(key, 0) + 1
        runs = max(per_cell.values(), default=0)
        expected_runs = sum(
            max(int(summary[c]["runs"]) if c in summary else 0, per_cell.get(c, runs)) for c in set(per_cell) | set(summary)
        )
    from .certificate import tables_section

    text = render_tables(summary, command=command, expected_runs=expected_runs)
    section = tables_section(results_dir)
    if section:
        text = text.rstrip("\n") + "\n\n" + "\n".join(section)
    target = Path(out) if out else Path(results_dir) / "tables.md"
    write_text_atomic(target, text + "\n")
    write_json_atomic(
        target.with_name("summary.json"),
        [{"game": k[0], "spec": k[1], "algorithm": k[2], **v} for k, v in sorted(summary.items(), key=lambda kv: (kv[0][0], kv[0][1], _alg_order(kv[0][2])))],
    )
    return target
