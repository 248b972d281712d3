"""Atomic writes leave the old file or the new one, with the usual permissions."""

from __future__ import annotations

import json
import os
import stat

import pytest

from lfd_daemon.files import atomic_write, atomic_write_json, json_text


def test_written_with_umask_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "a.json", {"x": 1})
    finally:
        os.umask(mask)
    mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    assert mode == 0o666 & ~0o022 or mode == 0o666 & ~mask


def test_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "s.json"
    atomic_write_json(path, {"v": 1})

    def boom(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(path, boom)
    assert path.read_text() == '{\n  "v": 1\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]


def test_json_text_puts_each_numeric_array_on_one_line_and_reads_back_equal():
    data = {"w": [[0.1 + 0.2, -1e-300], [3, 4.5]], "names": ["a", "b"], "flags": [True, False],
            "mixed": [1, "x"], "empty": [], "t": (1.0, 2.0), "nested": {"v": [1e300]}}
    text = json_text(data, 1)
    assert json.loads(text) == json.loads(json.dumps(data))  # full precision, same values
    lines = text.splitlines()
    assert ' "w": [[0.30000000000000004, -1e-300], [3, 4.5]],' in lines
    assert '  "v": [1e+300]' in lines
    assert ' "flags": [' in lines and ' "names": [' in lines  # not numbers: one per line
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError):
            json_text({"w": [1.0, bad]}, 1)
        with pytest.raises(ValueError):
            json_text({"w": bad}, 1)
