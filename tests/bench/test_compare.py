"""``python -m marl_spec.bench.compare``: cells present in both folders, over their common seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from marl_spec.bench.compare import compare_folders, main


def _write(root: Path, game: str, k: int, seed: int, welfare: float, eps: float, samples: int) -> None:
    path = root / "runs" / game / f"phi{k}" / "high-nash" / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"game": game, "spec": k, "algorithm": "high-nash", "seed": seed, "status": "ok",
                                "welfare": welfare, "epsilon_min": eps, "samples": samples}))


def test_identical_folders_give_p_one_and_shifted_ones_a_small_p(tmp_path: Path) -> None:
    for seed in range(8):
        _write(tmp_path / "a", "intersection", 1, seed, 0.33 + 0.001 * seed, 1e-3 * seed, 1_000_000 + seed)
        _write(tmp_path / "b", "intersection", 1, seed, 0.33 + 0.001 * seed, 1e-3 * seed, 1_000_000 + seed)
        _write(tmp_path / "c", "intersection", 1, seed, 0.50 + 0.001 * seed, 1e-3 * seed, 1_000_000 + seed)
    _write(tmp_path / "c", "gridworld", 1, 0, 0.9, 0.0, 5)  # (only in one folder: not compared)
    same = compare_folders(tmp_path / "a", tmp_path / "b")
    assert same.count("| 1.00 |") == 3 and "gridworld" not in same
    shifted = compare_folders(tmp_path / "a", tmp_path / "c")
    welfare_row = next(line for line in shifted.splitlines() if "| welfare |" in line)
    assert float(welfare_row.rsplit("|", 2)[1]) < 0.01


def test_a_folder_without_runs_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        main([str(tmp_path), str(tmp_path)])
