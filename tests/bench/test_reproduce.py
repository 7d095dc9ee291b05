"""``python -m marl_spec.bench.reproduce``: a stored cell rerun gives its record again; an altered
record is reported field by field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from marl_spec.bench.reproduce import main, reproduce
from marl_spec.bench.runner import RunTask, run_task


def test_a_stored_cell_is_reproduced_and_an_altered_one_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task = RunTask("single-lane", 1, "nvi", 0, str(tmp_path), settings={"samples_per_pair": 50})
    record = run_task(task)
    assert record["status"] == "ok"
    [line] = list(reproduce(tmp_path))
    assert line["identical"] and line["differences"] == {}
    altered = dict(record, welfare=record["welfare"] + 0.25)
    task.path.write_text(json.dumps(altered))
    assert main([str(tmp_path), "--algorithms", "nvi"]) == 1
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert not printed["identical"]
    assert set(printed["differences"]) == {"welfare"}
    assert printed["differences"]["welfare"] == [altered["welfare"], record["welfare"]]
    assert list(reproduce(tmp_path, algorithms=["maqrm"])) == []


def test_an_unreadable_record_is_reported_not_skipped(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    broken = tmp_path / "runs" / "single-lane" / "phi1" / "nvi" / "seed3.json"
    broken.parent.mkdir(parents=True)
    broken.write_text('{"status": "ok", "welf')  # cut off mid-write
    [line] = list(reproduce(tmp_path))
    assert not line["identical"] and line["problem"] and line["record"] == str(broken)
    assert main([str(tmp_path), "--seeds", "3"]) == 1
    assert json.loads(capsys.readouterr().out.strip())["problem"] == line["problem"]
    assert list(reproduce(tmp_path, seeds=[0])) == [] and list(reproduce(tmp_path, algorithms=["maqrm"])) == []
