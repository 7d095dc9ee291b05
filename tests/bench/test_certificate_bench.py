"""The certificate benchmark's tables: the bound's own sample projection, soundness flags, resume."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from marl_spec.bench import certificate as bench
from marl_spec.certificate.confidence import samples_needed
from marl_spec.jsonio import write_json_atomic


def record(epsilon_bound: float | None, epsilon_min: float | None, *, method: str = "exact", status: str = "ok",
           pairs: int = 1000, heldout: int = 1_800_000, adaptive: bool = False) -> dict[str, Any]:
    cert = None if epsilon_bound is None else {"epsilon_bound": epsilon_bound, "p": 0.05, "pairs": pairs,
                                               "heldout_samples": heldout, "samples": heldout * 10 // 9, "agents": {}}
    return {
        "game": "single-lane", "spec": 1, "algorithm": "high-nash", "seed": 0, "status": status,
        "epsilon_bound": epsilon_bound, "certificate": cert, "epsilon_min": epsilon_min, "epsilon_min_method": method,
        "samples": 3_000_000, "welfare": 1.0, "wall_time": 1.0, "cpu_time": 1.0, "settings": {},
        "stats": {"joint_actions": 8, **({"adaptive_estimation": [{"round": 0}]} if adaptive else {})},
    }


def test_the_rest_cell_projection_is_the_smallest_count_its_formula_allows() -> None:
    proj = bench.projection(record(0.2, 0.0))
    assert proj is not None
    alpha = 0.05 / (2 * 100_000 * 8) / 4  # p / (2 · max_pairs) / |levels| / (2 sides · 2 cells)
    assert proj["alpha"] == pytest.approx(alpha)
    n = 1800
    w = 1 - alpha ** (1 / n)
    m = math.log(1 - 0.2) / math.log(1 - w)  # ε̄ = 1 − (1 − w)^m
    assert proj["loose_cells"] == pytest.approx(m)
    need = proj["per_pair_rest"]

    def bound(k: int) -> float:
        return 1 - (1 - (1 - alpha ** (1 / k))) ** m

    assert bound(need) <= 0.05 < bound(need - 1)
    assert need == samples_needed(1 - 0.95 ** (1 / m), alpha)
    assert proj["per_pair_sqrt"] == math.ceil(1800 * (0.2 / 0.05) ** 2)
    assert proj["total_rest"] == math.ceil(need / 0.9) * 1000 and proj["total_sqrt"] > proj["total_rest"]
    # adaptive estimation splits the failure over its levels: smaller α, more samples for the same ε̄
    assert bench.projection(record(0.2, 0.0, adaptive=True))["alpha"] < alpha


def test_no_projection_when_certified_or_without_a_bound() -> None:
    assert bench.projection(record(0.04, 0.0)) is None
    assert bench.projection(record(None, None, status="timeout")) is None
    assert bench.projection(record(1.0, 0.0))["total_rest"] is None  # nothing to scale from


def _write(out: Path, task: Any, rec: dict[str, Any]) -> None:
    write_json_atomic(
        task.path, {**rec, "game": task.game, "spec": task.spec, "algorithm": task.algorithm, "seed": task.seed}
    )


def test_tables_flag_a_violation_loudly_and_say_what_is_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenarios = [("single-lane", 1), ("single-lane", 2)]
    tasks = bench.tasks(tmp_path, [0], scenarios)
    assert [t.algorithm for t in tasks] == ["high-nash", "high-nash-planned"] * 2
    _write(tmp_path, tasks[0], record(0.08, 0.001))  # sound, not certified
    _write(tmp_path, tasks[1], record(0.02, 0.0))  # certified
    _write(tmp_path, tasks[2], record(0.01, 0.03))  # ε̄ < ε_min: a violation
    _write(tmp_path, tasks[3], record(0.5, 0.9, method="learned"))  # no exact value: not checked
    rows = bench.summarize(tmp_path, [0], scenarios)
    assert [r["sound"] for r in rows] == [True, True, False, None]
    assert [r["certified"] for r in rows] == [False, True, True, False]
    md = bench.markdown(rows, [0], "CMD")
    assert "1 VIOLATION(S)" in md and "single-lane φ2 high-nash seed 0" in md and "**NO**" in md
    assert "- high-nash-planned: single-lane φ1" in md
    code = bench.main(["--out", str(tmp_path), "--seeds", "1", "--games", "single-lane", "--tables-only"])
    assert code == 1  # a violation fails the command
    assert "SOUNDNESS VIOLATION: single-lane φ2 high-nash seed 0" in capsys.readouterr().err
    data = json.loads((tmp_path / "certificate.json").read_text())
    assert len(data["runs"]) == 12 and sum(r["status"] == "missing" for r in data["runs"]) == 8
    md = (tmp_path / "certificate.md").read_text()
    assert "Runs recorded: 4 of 12" in md and "Not run yet (8): single-lane φ3 high-nash seed 0;" in md


def test_tables_only_keeps_the_command_that_made_the_records(tmp_path: Path) -> None:
    write_json_atomic(
        tmp_path / "certificate.json", {"command": "python -m marl_spec.bench.certificate --out results --seeds 3"}
    )
    assert bench.main(["--out", str(tmp_path), "--seeds", "1", "--games", "intersection", "--tables-only"]) == 0
    assert "--seeds 3\n" in (tmp_path / "certificate.md").read_text()


def test_results_tables_carry_the_certificate_table(tmp_path: Path) -> None:
    from marl_spec.bench.tables import write_tables

    assert "## The certificate" not in write_tables(tmp_path).read_text()  # no certificate benchmark here
    scenarios = [("single-lane", 1)]
    tasks = bench.tasks(tmp_path, [0], scenarios)
    _write(tmp_path, tasks[0], record(0.08, 0.001))
    _write(tmp_path, tasks[1], record(0.02, 0.0, adaptive=True))
    bench.write_outputs(tmp_path, [0], scenarios, command="CMD")
    text = write_tables(tmp_path).read_text()
    section = text[text.index("## The certificate ε̄ (every scenario)"):]
    assert "(`CMD`; 2 of 2 runs recorded)" in section and "soundness: 2 of 2 runs" in section
    assert "| single-lane φ1 | 0.080 | 0/1 | 3.00 | 0.020 | 1/1 | 3.00 |" in section
