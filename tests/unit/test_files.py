"""Atomic writes leave the old file or the new one, with the usual permissions."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import pytest

from lfd_daemon.files import atomic_write, atomic_write_json, json_text, staged_dir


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


_HOLDER = """
import sys, time
from pathlib import Path
from lfd_daemon.files import atomic_write, staged_dir
out = Path(sys.argv[1])
def wait(f):
    f.write(b"half")
    f.flush()
    print("writing", flush=True)
    time.sleep(600)
with staged_dir(out, ()) as tmp:
    (tmp / "run.rrd").write_bytes(b"x" * 1000)
    atomic_write(out.parent / "skills.json", wait)
"""


def _leftovers(parent):
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def _age(parent, seconds):
    for p in parent.iterdir():
        t = p.stat().st_mtime - seconds
        os.utime(p, (t, t))


def _writer(out):
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline() == "writing\n"
    return proc


def test_what_a_killed_writer_left_goes_with_the_next_write_and_a_live_ones_stays(tmp_path):
    """kill -9 (or a power loss) runs no cleanup: a staging directory and a temporary file
    stayed beside their outputs for ever. A writer's lock tells a dead one from a live one."""
    live = _writer(tmp_path / "out")
    try:
        _age(tmp_path, 3600)  # old, but its writer is alive: kept
        with staged_dir(tmp_path / "out", ()) as tmp:
            (tmp / "a").write_text("1")
        atomic_write_json(tmp_path / "skills.json", {"v": 1})
        left = _leftovers(tmp_path)
        assert len(left) == 2 and left[0].startswith(".out.") and left[0].endswith(".partial")
        assert left[1].startswith(".skills.json.") and left[1].endswith(".tmp")
    finally:
        live.kill()
        live.wait()
    _age(tmp_path, 3600)
    with staged_dir(tmp_path / "out", ()) as tmp:
        (tmp / "a").write_text("3")
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".partial")] == []
    atomic_write_json(tmp_path / "skills.json", {"v": 2})
    assert _leftovers(tmp_path) == []
    assert (tmp_path / "out" / "a").read_text() == "3"
    assert json.loads((tmp_path / "skills.json").read_text()) == {"v": 2}


def test_a_young_unlocked_staging_directory_is_kept(tmp_path):
    """Between creating its directory and locking it a writer holds no lock: age guards it."""
    (tmp_path / ".out.abc.partial").mkdir()
    with staged_dir(tmp_path / "out", ()):
        pass
    assert _leftovers(tmp_path) == [".out.abc.partial"]
    _age(tmp_path, 120)
    with staged_dir(tmp_path / "out", ()):
        pass
    assert _leftovers(tmp_path) == []
