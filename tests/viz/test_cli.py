"""The render / graph / plot subcommands, including runs without a display or Graphviz."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from marl_spec.cli import main


def test_render_graph_plot_subcommands(
    intersection_result: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = tmp_path / "result.json"
    result.write_text(json.dumps(intersection_result))
    assert main(["render", str(result), "--out", str(tmp_path / "r.png"), "--frames", "0,1,2", "--deviate", "0",
                 "--deviation-step", "1"]) == 0
    assert "agent_0 deviates" in capsys.readouterr().out
    assert (
        main(["graph", "intersection", "--spec", "1", "--result", str(result), "--out", str(tmp_path / "g.svg")]) == 0
    )
    assert main(["graph", "intersection", "--spec", "1", "--agent", "2", "--out", str(tmp_path / "a.png")]) == 0
    assert main(["graph", "intersection", "--spec", "1", "--active", "0,2", "--no-edge-labels",
                 "--out", str(tmp_path / "b.png")]) == 0
    assert all((tmp_path / name).stat().st_size > 0 for name in ("r.png", "g.svg", "a.png", "b.png"))
    assert main(["plot", str(tmp_path / "empty")]) == 2  # bad input: no such results folder
    (tmp_path / "empty").mkdir()
    assert main(["plot", str(tmp_path / "empty")]) == 2  # bad input: no run files in it
    assert main(["graph", "intersection", "--spec", "1", "--agent", "9", "--out", str(tmp_path / "x.png")]) == 2


def test_commands_work_without_display_and_without_graphviz(
    intersection_result: dict[str, Any], tmp_path: Path
) -> None:
    result = tmp_path / "result.json"
    result.write_text(json.dumps(intersection_result))
    env = {
        k: v for k, v in os.environ.items() if k not in {"DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER", "MPLBACKEND"}
    }
    empty_bin = tmp_path / "bin"  # a PATH on which there is no `dot`
    empty_bin.mkdir()
    env["PATH"] = str(empty_bin)
    code = (
        "import sys; from marl_spec.cli import main; "
        f"sys.exit(main(['render', {str(result)!r}, '--out', {str(tmp_path / 'r.gif')!r}]) or "
        f"main(['graph', 'intersection', '--spec', '1', '--layout', 'dot', '--out', {str(tmp_path / 'g.svg')!r}]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "r.gif").stat().st_size > 0 and (tmp_path / "g.svg").stat().st_size > 0
