"""Result plots: welfare, ε_min and samples per game, spec and algorithm (§6.7.3).

``plot_results(results_dir, out_dir)`` reads the harness' run files
``<results_dir>/runs/<game>/phi<k>/<algorithm>/seed<s>.json`` and writes, for each game,
``<out_dir>/<game>.png`` and ``.svg``: a grid of three panels stacked over the specs, with a
caption (``CAPTION``) explaining every mark,

- welfare per spec and algorithm (mean over the runs that finished, error bars one standard
  deviation; the count of finished runs above each bar) with the thesis' figure as a ◆ marker;
- ε_min likewise;
- samples per run on a log axis (one dot per run) with the thesis' figure as a ◆.

The thesis' figures (Tables 6.1-6.3) are ``marl_spec.published.THESIS_FIGURES``. Drawing is matplotlib on an Agg canvas (no display needed).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import DependencyNotInstalled
from ..published import ALGORITHMS, THESIS_FIGURES, ThesisFigure
from .common import save_figure

__all__ = [
    "ThesisFigure", "THESIS_FIGURES", "FIGURE_FORMATS", "RunRecord", "load_runs", "plot_results", "ALGORITHMS", "CAPTION",
]

logger = logging.getLogger(__name__)


_ALGORITHM_COLORS = {
    "high-nash": "#1f77b4", "high-nash-planned": "#9467bd", "nvi": "#ff7f0e", "maqrm": "#2ca02c", "high-nash-exact": "#7f7f7f",
}
_EXTRA_COLORS = ("#9467bd", "#8c564b", "#e377c2", "#17becf")
_TITLES = {"single-lane": "Single Lane", "intersection": "Intersection", "gridworld": "Gridworld"}


@dataclass(frozen=True)
class RunRecord:
    """The fields of one run file that the plots read."""

    game: str
    spec: int
    algorithm: str
    seed: int
    status: str
    welfare: float | None
    epsilon_min: float | None
    samples: float | None
    wall_time: float | None
    path: Path
    epsilon_bound: float | None = None


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


_RUN = re.compile(r"phi(\d+)$")


def load_runs(results_dir: str | os.PathLike[str]) -> list[RunRecord]:
    """Every run file under ``results_dir`` (its ``runs/`` folder, or the folder itself).

    Files that are not valid JSON objects are skipped with a warning.
    """
    root = Path(results_dir)
    base = root / "runs" if (root / "runs").is_dir() else root
    records = []
    for path in sorted(base.glob("*/phi*/*/seed*.json")):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            logger.warning("skipping %s: %s", path, exc)
            continue
        if not isinstance(data, dict):
            logger.warning("skipping %s: not a JSON object", path)
            continue
        game_dir, spec_dir, alg_dir = path.parts[-4], path.parts[-3], path.parts[-2]
        match = _RUN.match(spec_dir)
        spec = data.get("spec", int(match.group(1)) if match else 0)
        seed_text = path.stem.removeprefix("seed")
        samples = data.get("samples")
        total = samples.get("total") if isinstance(samples, Mapping) else samples
        records.append(
            RunRecord(
                game=str(data.get("game", game_dir)),
                spec=int(spec) if str(spec).isdigit() else 0,
                algorithm=str(data.get("algorithm", alg_dir)),
                seed=int(data.get("seed", int(seed_text) if seed_text.isdigit() else 0)),
                status=str(data.get("status", "ok")),
                welfare=_number(data.get("welfare")),
                epsilon_min=_number(data.get("epsilon_min")),
                samples=_number(total),
                wall_time=_number(data.get("wall_time")),
                path=path,
                epsilon_bound=_number(data.get("epsilon_bound")),
            )
        )
    return records


def _mean_std(values: Iterable[float]) -> tuple[float, float] | None:
    vals = list(values)
    if not vals:
        return None
    mean = sum(vals) / len(vals)
    var = sum((v - mean) ** 2 for v in vals) / (len(vals) - 1) if len(vals) > 1 else 0.0
    return mean, math.sqrt(var)


def _algorithms(records: Iterable[RunRecord]) -> list[str]:
    found = {r.algorithm for r in records}
    return [a for a in ALGORITHMS if a in found] + sorted(found - set(ALGORITHMS))


def _color(algorithm: str, extras: list[str]) -> str:
    if algorithm in _ALGORITHM_COLORS:
        return _ALGORITHM_COLORS[algorithm]
    return _EXTRA_COLORS[extras.index(algorithm) % len(_EXTRA_COLORS)] if algorithm in extras else "#7f7f7f"


CAPTION = (
    "Bars: mean over our finished runs (status ok); black whiskers: ±1 standard deviation over those runs. "
    "k/n above a welfare bar: k of the n recorded runs finished (the others timed out, failed or found no equilibrium). "
    "Dots (samples): one per finished run, log scale. "
    "◆: the thesis' figure (Tables 6.1-6.3); dotted whiskers: its ±1 sd. "
    "▬ (ε_min panel): our mean ε̄, the certificate's upper bound on ε_min from the samples alone (▲ at the top: "
    "above the axis, its value printed); dotted line: ε = 0.05, below which ε̄ certifies. "
    "“thesis t/o”: the thesis reports that this algorithm timed out on this spec (no figure). "
    "No bar and no ◆: neither we nor the thesis have a finished run."
)
"""What every mark of a result plot means (drawn under the panels)."""


def _plot_game(game: str, records: list[RunRecord], thesis: Mapping[int, Mapping[str, ThesisFigure | None]]) -> Any:
    """One figure: a grid of three panels (welfare, ε_min, samples) stacked over the specs, a
    legend of the algorithms and the ``CAPTION``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    specs = sorted({r.spec for r in records} | set(thesis))
    algorithms = _algorithms(records)
    for alg in ALGORITHMS:
        if alg not in algorithms and any(thesis.get(k, {}).get(alg) for k in specs):
            algorithms.append(alg)
    extras = [a for a in algorithms if a not in _ALGORITHM_COLORS]
    width = 0.8 / max(1, len(algorithms))
    fig = Figure(figsize=(max(8.0, 1.6 * len(specs) * max(1, len(algorithms)) / 2), 10.5), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    panels = (("welfare", "welfare (mean of the agents' J_i)"), ("epsilon_min", "ε_min (best gain from deviating)"),
              ("samples", "simulator steps per run"))
    for ax, (field, label) in zip(axes, panels):
        bounds: list[tuple[float, float, str]] = []  # (x, mean ε̄, color), drawn once the axis is set
        for j, alg in enumerate(algorithms):
            color = _color(alg, extras)
            for s_index, k in enumerate(specs):
                x = s_index + (j - (len(algorithms) - 1) / 2) * width
                runs = [r for r in records if r.spec == k and r.algorithm == alg]
                finished = [r for r in runs if r.status == "ok"]
                figure = thesis.get(k, {}).get(alg)
                thesis_timeout = figure is None and alg in thesis.get(k, {})
                if field == "samples":
                    values = [r.samples for r in finished if r.samples is not None and r.samples > 0]
                    if values:
                        offsets = [((n % 5) - 2) * width * 0.12 for n in range(len(values))]
                        ax.scatter([x + o for o in offsets], values, s=18, color=color, alpha=0.8, zorder=3)
                    if figure is not None:
                        ax.scatter([x], [figure.samples_millions * 1e6], marker="D", s=40, facecolor="white",
                                   edgecolor="black", zorder=4)
                    continue
                values = [getattr(r, field) for r in finished if getattr(r, field) is not None]
                if field == "epsilon_min":
                    eps_bar = [r.epsilon_bound for r in finished if r.epsilon_bound is not None]
                    if eps_bar:
                        bounds.append((x, sum(eps_bar) / len(eps_bar), color))
                stats = _mean_std(values)
                if stats is not None:
                    ax.bar([x], [stats[0]], width=width * 0.9, color=color, alpha=0.85, zorder=2)
                    if len(values) > 1:
                        ax.errorbar([x], [stats[0]], yerr=[stats[1]], color="black", capsize=3, linewidth=1, zorder=3)
                if runs and field == "welfare":
                    ax.text(x, 1.03, f"{len(finished)}/{len(runs)}", ha="center", va="bottom", fontsize=8, color=color)
                if figure is not None:
                    value = figure.welfare if field == "welfare" else figure.epsilon_min
                    ax.scatter([x], [value], marker="D", s=34, facecolor="white", edgecolor="black", zorder=4)
                    if field == "welfare" and figure.welfare_std:
                        ax.errorbar([x], [value], yerr=[figure.welfare_std], color="#555555", capsize=2,
                                    linewidth=0.8, linestyle=":", zorder=4)
                elif thesis_timeout:
                    ax.text(x, 0.92, "thesis\nt/o", ha="center", va="top", fontsize=7.5, color="#555555",
                            transform=ax.get_xaxis_transform())
        ax.set_ylabel(label, fontsize=10)
        ax.tick_params(labelsize=10)
        ax.grid(axis="y", alpha=0.3, zorder=0)
        if field == "samples":
            ax.set_yscale("log")
        else:
            ax.set_ylim(0, 1.15 if field == "welfare" else max(0.1, ax.get_ylim()[1]))
        if field == "epsilon_min":
            _draw_bounds(ax, bounds, width)
    axes[-1].set_xticks(range(len(specs)), [f"φ{k}" for k in specs])
    axes[-1].set_xlabel("specification", fontsize=10)
    handles = [Line2D([], [], color=_color(a, extras), marker="s", linestyle="", markersize=9, label=a) for a in algorithms]
    handles.append(Line2D([], [], marker="D", linestyle="", markerfacecolor="white", markeredgecolor="black",
                          label="thesis (Tables 6.1-6.3)"))
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.965), fontsize=10,
               ncol=len(handles), frameon=False)
    fig.suptitle(f"{_TITLES.get(game, game)}: our runs beside the thesis' figures", fontsize=12)
    fig.text(0.02, 0.01, _wrap(CAPTION, 150), fontsize=8.5, ha="left", va="bottom", color="#333333")
    fig.tight_layout(rect=(0, 0.1, 1, 0.94))
    return fig


def _draw_bounds(ax: Any, bounds: list[tuple[float, float, str]], width: float) -> None:
    """ε̄ beside ε_min: a bar-wide mark at each cell's mean ε̄, a ▲ with its value where it lies above
    the axis, and the ε = 0.05 line."""
    top = ax.get_ylim()[1]
    ax.axhline(0.05, color="#444444", linestyle=":", linewidth=1, zorder=1)
    for x, value, color in bounds:
        if value <= top:
            ax.hlines([value], x - width * 0.45, x + width * 0.45, colors="black", linewidth=2.2, zorder=5)
            ax.hlines([value], x - width * 0.45, x + width * 0.45, colors=color, linewidth=1.2, zorder=6)
        else:
            ax.scatter([x], [top * 0.97], marker="^", s=30, color=color, edgecolor="black", zorder=5)
            ax.text(x, top * 0.9, f"{value:.2f}", ha="center", va="top", fontsize=7, color="#333333", rotation=90)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


FIGURE_FORMATS = (
    "avif", "eps", "gif", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz", "tif", "tiff", "webp",
)
"""The file formats matplotlib's Agg canvas writes (with pillow for avif, gif and webp)."""


def plot_results(
    results_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    formats: Iterable[str] = ("png", "svg"),
    thesis: Mapping[str, Mapping[int, Mapping[str, ThesisFigure | None]]] | None = None,
) -> dict[str, list[Path]]:
    """One figure per game with welfare, ε_min and samples per spec and algorithm.

    Args:
        results_dir: the results folder (holding ``runs/``) or its ``runs/`` folder.
        out_dir: where ``<game>.png`` / ``<game>.svg`` go (created if needed).
        formats: file formats to write.
        thesis: the comparison figures (default ``THESIS_FIGURES``).

    Returns:
        game → the files written. A results folder without runs gives an empty mapping.

    Raises:
        ValueError: a format that is not one of ``FIGURE_FORMATS`` (before any work).
        DependencyNotInstalled: matplotlib is missing.
    """
    formats = list(formats)
    unknown = [f for f in formats if f.lower() not in FIGURE_FORMATS]
    if unknown or not formats:
        shown = ", ".join(map(repr, unknown)) or "(none)"
        raise ValueError(f"figure format {shown} is not one of {', '.join(FIGURE_FORMATS)}")
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise DependencyNotInstalled('result plots need matplotlib; pip install "marl-spec[viz]"') from exc
    thesis = THESIS_FIGURES if thesis is None else thesis
    records = load_runs(results_dir)
    out = Path(out_dir)
    written: dict[str, list[Path]] = {}
    for game in sorted({r.game for r in records}):
        fig = _plot_game(game, [r for r in records if r.game == game], thesis.get(game, {}))
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for fmt in formats:
            path = out / f"{game}.{fmt}"
            save_figure(fig, path)
            paths.append(path)
        written[game] = paths
    return written
