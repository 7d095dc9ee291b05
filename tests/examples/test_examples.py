"""Smoke tests of ``examples/``: each script runs with small settings and prints its outcome."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, timeout: float = 120) -> str:
    """Run ``examples/<name>`` as a user would (``python examples/<name> ...``); its stdout."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False,
    )
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_quickstart(tmp_path: Path) -> None:
    out = run_example("quickstart.py", "--fast", "--out", str(tmp_path / "policy.json"))
    assert re.search(r"verdict: (PAC-certified|not certified: )", out)
    # Intersection φ1 with planned candidates: the east-west car goes first, and the NS cars are
    # paid where its move fails (the thesis' path policies: 0.33)
    welfare = float(re.search(r"exact: welfare ([0-9.]+)", out).group(1))
    eps_min = float(re.search(r"epsilon_min ([0-9.]+)", out).group(1))
    assert welfare > 0.35 and eps_min <= 0.05
    assert "(same: True)" in out and (tmp_path / "policy.json").exists()


def test_custom_game() -> None:
    out = run_example("custom_game.py", "--fast")
    assert "conformance checks passed" in out
    assert "left: achieve at_goal(left) ensuring safe" in out
    assert re.search(r"verdict: (PAC-certified|not certified: )", out)
    welfare = float(re.search(r"exact: welfare ([0-9.]+)", out).group(1))
    eps_min = float(re.search(r"epsilon_min ([0-9.]+)", out).group(1))
    assert welfare > 0.95 and eps_min <= 0.05  # one robot waits in the bay, both get through
    assert re.search(r"waited in the bay: \['(left|right)'\]", out)


def test_deploy_policy_shows_the_punishment_switch_and_the_collision() -> None:
    out = run_example("deploy_policy.py", "--fast", "--deviate", "agent_1", "--action", "1", "--seed", "2")
    lines = out.splitlines()
    switch = next(i for i, line in enumerate(lines) if "left the plan" in line)
    assert "agent_1 left the plan at t=0" in lines[switch]
    assert lines[switch - 1].split()[-1] == "-"  # nobody punished before the deviation ...
    assert lines[switch + 1].split()[-1] == "agent_1"  # ... agent_1 punished right after it
    crash = [line for line in lines if line.endswith("COLLISION")]
    assert crash and all("agent_1" in line for line in crash)  # car 2 parks in the crossing, car 1 runs into it
    assert re.search(r"agent_1: not satisfied", out)  # rushing does not pay


def test_deploy_policy_without_deviation_follows_the_plan() -> None:
    out = run_example("deploy_policy.py", "--fast")  # no --deviate: the plan
    assert "left the plan" not in out and "COLLISION" not in out
    assert re.search(r"agent_2: satisfied", out)


def test_compare_baselines() -> None:
    out = run_example("compare_baselines.py", "--fast", timeout=300)
    lines = out.splitlines()
    assert lines[1].startswith("settings: high-nash {'edge_steps': 4000")
    rows = {line.split()[0]: line.split() for line in lines[3:]}
    assert set(rows) == {"high-nash", "nvi", "maqrm"}
    assert all(r[1] in ("ok", "no-equilibrium") for r in rows.values())
    assert float(rows["high-nash"][2]) == pytest.approx(1 / 3, abs=0.01)
    assert float(rows["high-nash"][3]) <= 0.05
