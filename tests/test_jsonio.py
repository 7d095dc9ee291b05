"""Atomic writes and JSON files at the bottom layer: a full disk leaves no temporary file and names
the destination, a special file is never replaced by a regular one, a link is written through,
and a file too large is refused before it is read."""

from __future__ import annotations

import errno
import json
import os
import stat
import time
from pathlib import Path
from typing import Any

import pytest

from marl_spec import jsonio
from marl_spec.jsonio import MAX_JSON_BYTES, JSONFileError, read_json_file, write_json_atomic, write_text_atomic


class _FullDisk:
    """``os.fdopen`` whose files fail with ENOSPC after ``room`` characters, as a full disk does."""

    def __init__(self, room: int) -> None:
        self.room = room
        self.real = os.fdopen

    def __call__(self, fd: int, *args: Any, **kwargs: Any) -> Any:
        handle = self.real(fd, *args, **kwargs)
        room = self.room
        write = handle.write

        def limited(text: str) -> int:
            nonlocal room
            if len(text) > room:
                write(text[:room])
                raise OSError(errno.ENOSPC, "No space left on device")
            room -= len(text)
            return write(text)

        handle.write = limited
        return handle


@pytest.mark.parametrize("room", [0, 10])
@pytest.mark.parametrize("writer", ["json", "text"])
def test_a_full_disk_leaves_no_temporary_file_and_names_the_destination(
    room: int, writer: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "tables.md"
    target.write_text("the old tables\n")
    monkeypatch.setattr(jsonio.os, "fdopen", _FullDisk(room))
    with pytest.raises(OSError) as info:
        if writer == "json":
            write_json_atomic(target, {"rows": list(range(100))})
        else:
            write_text_atomic(target, "x" * 1000)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert str(target) in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tables.md"]  # no 0-byte tables.md…tmp
    assert target.read_text() == "the old tables\n"


@pytest.mark.parametrize("special", ["fifo", "/dev/null"])
def test_a_special_file_is_never_replaced_by_a_regular_file(special: str, tmp_path: Path) -> None:
    target = tmp_path / "out.json" if special == "fifo" else Path(special)
    if special == "fifo":
        os.mkfifo(target)
    before = os.stat(target).st_mode
    with pytest.raises(OSError, match="special file") as info:
        write_json_atomic(target, {"a": 1})
    assert info.value.filename == str(target) and os.stat(target).st_mode == before
    assert not stat.S_ISREG(os.stat(target).st_mode)


def test_a_folder_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(IsADirectoryError) as info:
        write_json_atomic(tmp_path, {"a": 1})
    assert info.value.filename == str(tmp_path)


def test_a_link_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_json_atomic(link, {"a": 1})
    assert link.is_symlink() and json.loads(real.read_text()) == {"a": 1}


def test_data_that_is_not_json_leaves_the_target_untouched(tmp_path: Path) -> None:
    target = tmp_path / "r.json"
    target.write_text("{}")
    with pytest.raises(TypeError):
        write_json_atomic(target, {"a": object()})
    assert target.read_text() == "{}" and sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:  # 50 MB of a sparse file: nothing to read, everything to refuse
        fh.truncate(50_000_000)
    monkeypatch.setattr(Path, "read_bytes", lambda self: pytest.fail("read a file larger than the limit"))
    t0 = time.perf_counter()
    with pytest.raises(JSONFileError, match=r"is 50\.0 MB, more than the 40 MB") as info:
        read_json_file(big, "result file")
    assert time.perf_counter() - t0 < 0.5 and info.value.path == str(big)
    assert MAX_JSON_BYTES == 40_000_000


def test_a_fifo_to_read_is_named_as_such(tmp_path: Path) -> None:
    fifo = tmp_path / "r.json"
    os.mkfifo(fifo)
    with pytest.raises(JSONFileError, match="is a special file"):
        read_json_file(fifo)
