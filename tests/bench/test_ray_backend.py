"""The Ray backend runs the same grid (CI installs the `ray` extra; skipped where Ray is absent)."""

from __future__ import annotations

import json

import pytest

from marl_spec.bench import grid, pending_tasks, run_grid
from marl_spec.bench.runner import RunTask

ray = pytest.importorskip("ray")


def test_small_grid_on_a_local_ray_cluster(tmp_path) -> None:
    out = str(tmp_path)
    tasks = grid([("single-lane", [1])], ["maqrm"], 2, out, settings={"maqrm": {"steps": 20_000, "rollouts": 50}})
    slow = RunTask(game="intersection", spec=1, algorithm="maqrm", seed=0, out=out, settings={"steps": 10_000_000_000})
    events = []
    run_grid(
        [*tasks, slow],
        workers=2,
        timeout=20.0,
        backend="ray",
        on_event=lambda t, r: events.append((t.label, r["status"])),
    )
    statuses = dict(events)
    assert statuses[slow.label] == "timeout"
    assert [statuses[t.label] for t in tasks] == ["ok", "ok"]
    rec = json.loads(tasks[1].path.read_text())
    assert rec["algorithm"] == "maqrm" and rec["seed"] == 1 and rec["epsilon_min_method"] == "exact"
    assert pending_tasks([*tasks, slow]) == []
