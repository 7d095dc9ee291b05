"""Result plots on a small synthetic results folder (the harness' layout)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from marl_spec.viz import THESIS_FIGURES, load_runs, plot_results


def _write_runs(root: Path) -> None:
    rows = [
        ("intersection", 1, "high-nash", 0, "ok", 0.33, 0.0, 1.8e6),
        ("intersection", 1, "high-nash", 1, "ok", 0.34, 0.01, 1.9e6),
        ("intersection", 1, "nvi", 0, "ok", 0.32, 0.0, 1.9e6),
        ("intersection", 4, "maqrm", 0, "timeout", None, None, 2.0e6),
        ("single-lane", 4, "high-nash", 0, "ok", 0.67, 0.0, 3.0e6),
        ("single-lane", 4, "maqrm", 3, "error", None, None, None),
    ]
    for game, k, alg, seed, status, welfare, eps, samples in rows:
        path = root / "runs" / game / f"phi{k}" / alg / f"seed{seed}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {"game": game, "spec": k, "algorithm": alg, "seed": seed, "status": status, "welfare": welfare,
                "scores": {}, "epsilon_min": eps, "epsilon_min_method": "exact", "samples": {"total": samples},
                "wall_time": 1.0, "cpu_time": 1.0}
        path.write_text(json.dumps(data))
    bad = root / "runs" / "gridworld" / "phi1" / "nvi" / "seed0.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{not json")


def test_plot_writes_one_png_per_game(tmp_path: Path) -> None:
    _write_runs(tmp_path)
    written = plot_results(tmp_path, tmp_path / "plots", formats=("png",))
    assert sorted(written) == ["intersection", "single-lane"]  # the unreadable gridworld file is skipped
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == ["intersection.png", "single-lane.png"]


def test_load_runs_reads_the_harness_fields(tmp_path: Path) -> None:
    _write_runs(tmp_path)
    runs = load_runs(tmp_path / "runs")
    assert len(runs) == 6
    timeout = next(r for r in runs if r.status == "timeout")
    assert (timeout.game, timeout.spec, timeout.algorithm, timeout.welfare) == ("intersection", 4, "maqrm", None)
    assert next(r for r in runs if r.seed == 1).samples == pytest.approx(1.9e6)


def test_svg_too_and_empty_folders(tmp_path: Path) -> None:
    _write_runs(tmp_path)
    written = plot_results(tmp_path, tmp_path / "out", formats=("svg",))
    assert all(p.suffix == ".svg" and p.stat().st_size > 0 for paths in written.values() for p in paths)
    assert plot_results(tmp_path / "nothing", tmp_path / "none") == {}


def test_thesis_figures_cover_tables_6_1_to_6_3() -> None:
    assert sorted(THESIS_FIGURES) == ["gridworld", "intersection", "single-lane"]
    assert len(THESIS_FIGURES["single-lane"]) == 6 and len(THESIS_FIGURES["intersection"]) == 5
    assert THESIS_FIGURES["intersection"][2]["high-nash"].welfare_std == pytest.approx(0.10)
    assert THESIS_FIGURES["gridworld"][1]["maqrm"] is None  # timeout


def test_plot_is_a_captioned_grid_with_svg_text_kept_as_text(tmp_path: Path) -> None:
    from PIL import Image

    from marl_spec.viz.plots import CAPTION

    _write_runs(tmp_path)
    written = plot_results(tmp_path, tmp_path / "out", formats=("png", "svg"))
    png, svg = written["intersection"]
    with Image.open(png) as image:
        width, height = image.size
    assert height > 0.8 * width  # panels stacked, not a 1912×380 strip
    text = svg.read_text(encoding="utf-8")
    assert "<text" in text and "t/o" in text and "1/1" in text  # text, not glyph paths
    for mark in ("k/n", "◆", "thesis t/o", "±1 standard deviation"):
        assert mark in CAPTION
    assert "finished" in text and "Tables 6.1-6.3" in text
