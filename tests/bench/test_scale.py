"""The scale benchmark (``marl_spec.bench.scale``): one capped process per game, its figures in
results/scale.md, and a run that does not fit reported as such."""

from __future__ import annotations

import json

from marl_spec.bench.scale import GAMES, run_all, table


def test_a_game_runs_in_its_own_capped_process_and_lands_in_the_table(tmp_path) -> None:
    rows = run_all(["cars-3"], tmp_path, cap_gb=8, timeout=300)
    assert rows[0]["status"] == "ok" and rows[0]["verdict"] == "PAC-certified"
    assert 0 < rows[0]["peak_gb"] < 8 and rows[0]["samples"] > 0
    assert "estimation" in rows[0]["phase_peak_gb"]
    saved = json.loads((tmp_path / "scale.json").read_text())
    assert saved["runs"] == rows and "--games cars-3" in saved["command"]
    text = (tmp_path / "scale.md").read_text()
    assert "| cars-3: Intersection, NS starts [3, 3], EW starts [2] | 48 × 8 | ok |" in text


def test_a_run_that_does_not_fit_is_reported_with_what_it_reached(tmp_path) -> None:
    rows = run_all(["cars-3"], tmp_path, cap_gb=0.05, timeout=300)  # not even the imports fit
    assert rows[0]["status"] != "ok" and "samples" not in rows[0]
    text = table([{"game": "cars-8", "status": "out of memory", "phase": "estimation", "wall": 12.0,
                   "phase_peak_gb": {"estimation": 11.5}, "peak_gb": 11.9}], "cmd", 12)
    assert "| out of memory | 12.0 | 11.90 | — | — |" in text and "cars-8 (stopped in estimation): estimation 11.50" in text
    assert set(GAMES) >= {"cars-3", "cars-4", "cars-6", "cars-8", "robots-3"}


def test_a_run_stopped_at_the_time_limit_keeps_the_phase_and_memory_it_had_reached(tmp_path) -> None:
    rows = run_all(["cars-6"], tmp_path, cap_gb=8, timeout=8)
    assert rows[0]["status"] == "over the time limit (8 s)"
    assert rows[0]["phase"] and rows[0]["wall"] >= 4 and rows[0]["peak_gb"] > 0
    assert "over the time limit (8 s)" in (tmp_path / "scale.md").read_text()
