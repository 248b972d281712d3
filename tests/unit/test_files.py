"""Atomic writes leave the old file or the new one, with the usual permissions."""

from __future__ import annotations

import os
import stat

import pytest

from lfd_daemon.files import atomic_write, atomic_write_json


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
