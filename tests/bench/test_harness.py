"""The benchmark harness: parallel runs, timeouts recorded, resumable, tables written."""

from __future__ import annotations

import json

from marl_spec.bench import grid, pending_tasks, run_grid, summarize, write_tables
from marl_spec.bench.runner import RunTask, run_task


def test_tiny_grid_two_workers_timeout_recorded_and_nothing_rerun(tmp_path) -> None:
    out = str(tmp_path)
    tasks = grid([("single-lane", [1])], ["maqrm"], 2, out, settings={"maqrm": {"steps": 20_000, "rollouts": 50}})
    # a run that cannot finish in time: MAQRM with a budget of 10⁹ steps
    slow = RunTask(game="intersection", spec=1, algorithm="maqrm", seed=0, out=out, settings={"steps": 1_000_000_000})
    events = []
    ran = run_grid([*tasks, slow], workers=2, timeout=6.0, on_event=lambda t, r: events.append((t, r["status"])))
    assert len(ran) == 3 and len(events) == 3
    statuses = {t.label: s for t, s in events}
    assert statuses[slow.label] == "timeout"
    assert all(statuses[t.label] == "ok" for t in tasks)
    record = json.loads(slow.path.read_text())
    assert record["status"] == "timeout" and record["wall_time"] >= 6.0
    ok = json.loads(tasks[0].path.read_text())
    for key in ("game", "spec", "algorithm", "seed", "status", "welfare", "scores", "epsilon_min",
                "epsilon_min_method", "samples", "wall_time", "cpu_time", "settings"):
        assert key in ok
    assert ok["epsilon_min_method"] == "exact" and ok["settings"]["steps"] == 20_000
    # a second invocation finds every record and reruns nothing
    assert pending_tasks([*tasks, slow]) == []
    assert run_grid([*tasks, slow], workers=2, timeout=6.0) == []
    # tables: the cell of the timed-out run says so
    summary = summarize(out)
    assert summary[("intersection", 1, "maqrm")]["statuses"] == {"timeout": 1}
    assert summary[("single-lane", 1, "maqrm")]["terminated"] == 2
    text = write_tables(out, command="marl-search bench (test)").read_text()
    assert "marl-search bench (test)" in text and "| φ1 | maqrm |" in text and "1 timeout" in text


def test_an_error_is_recorded_and_can_be_rerun(tmp_path) -> None:
    bad = RunTask(game="single-lane", spec=1, algorithm="maqrm", seed=0, out=str(tmp_path), settings={"steps": -1})
    rec = run_task(bad)
    assert rec["status"] == "error" and "steps" in rec["message"]
    assert pending_tasks([bad]) == []
    assert pending_tasks([bad], rerun_errors=True) == [bad]


def test_bad_grid_arguments() -> None:
    import pytest

    with pytest.raises(ValueError, match="unknown algorithm"):
        grid([("single-lane", [1])], ["qmix"], 1, "x")
    with pytest.raises(ValueError, match="runs"):
        grid([("single-lane", [1])], ["maqrm"], 0, "x")
    with pytest.raises(ValueError, match="workers"):
        run_grid([], workers=0)


def test_tables_split_time_and_count_samples_by_phase(tmp_path) -> None:
    from marl_spec.jsonio import write_json_atomic

    for seed, (enum, est, roll) in enumerate([(1_000_000, 2_000_000, 400_000), (3_000_000, 2_000_000, 600_000)]):
        task = RunTask(game="single-lane", spec=1, algorithm="high-nash", seed=seed, out=str(tmp_path))
        write_json_atomic(
            task.path,
            {
                "game": "single-lane",
                "spec": 1,
                "algorithm": "high-nash",
                "seed": seed,
                "status": "ok",
                "welfare": 1.0,
                "scores": {},
                "epsilon_min": 0.0,
                "epsilon_min_method": "exact",
                "samples": enum + est + roll,
                "wall_time": 10.0 + seed,
                "algorithm_wall_time": 4.0 + 2 * seed,
                "evaluation_time": 6.0 - seed,
                "cpu_time": 1.0,
                "samples_by_phase": {
                    "enumeration": enum,
                    "estimation": est,
                    "evaluation": roll,
                    "total": enum + est + roll,
                },
            },
        )
    cell = summarize(tmp_path)[("single-lane", 1, "high-nash")]
    assert cell["algorithm_time"] == (5.0, 1.0) and cell["evaluation_time"] == (5.5, 0.5)
    assert cell["samples_by_phase_millions"] == {"enumeration": 2.0, "estimation": 2.0, "evaluation": 0.5}
    text = write_tables(tmp_path).read_text()
    # spec | enumeration | estimation | rollouts | without rollouts | thesis (Table 6.1 φ1: 3.02)
    assert "| φ1 | 2.00 | 2.00 | 0.50 | 4.00 | 3.02 |" in text
    assert "| 5.0 ± 1.0 | 5.5 ± 0.5 | 2 ok |" in text


def test_a_partial_grid_into_a_full_folder_counts_the_folders_grid(tmp_path) -> None:
    """Runs of one cell added to a folder of other full cells: the count covers every cell."""
    from marl_spec.jsonio import write_json_atomic

    def record(spec: int, seed: int) -> None:
        task = RunTask(game="single-lane", spec=spec, algorithm="maqrm", seed=seed, out=str(tmp_path))
        write_json_atomic(task.path, {
            "game": "single-lane", "spec": spec, "algorithm": "maqrm", "seed": seed, "status": "ok", "welfare": 1.0,
            "scores": {}, "epsilon_min": 0.0, "epsilon_min_method": "exact", "samples": 1, "wall_time": 1.0,
        })

    for seed in range(3):
        record(1, seed)
    record(2, 0)
    tasks = grid([("single-lane", [2])], ["maqrm"], 3, str(tmp_path))
    assert "Runs recorded: 4 of 6 (in progress" in write_tables(tmp_path, tasks=tasks).read_text()
    for seed in (1, 2):
        record(2, seed)
    assert "Runs recorded: 6 of 6 (complete)" in write_tables(tmp_path, tasks=tasks).read_text()
