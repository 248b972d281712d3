"""`lfd-daemon demo`: the whole system on the bundled recording, fast and over Zenoh."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from lfd_daemon.cli import main
from lfd_daemon.commands.demo import PICK, PLACE


def _check(out_execute, figures, label: str) -> dict:
    s = json.loads((out_execute / "summary.json").read_text())
    assert (out_execute / "run.rrd").stat().st_size > 0
    assert np.allclose(s["pick"], PICK) and np.allclose(s["place"], PLACE)
    figures.record(f"demo{label} object error", s["object_error_m"] * 1e3, "mm", "<= 20")
    assert s["object_error_m"] <= 0.02
    assert s["close_error_m"] <= 0.01 and s["open_error_m"] <= 0.01
    return s


def test_demo_fast(tmp_path, capsys, figures):
    assert main(["demo", "--fast", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for row in ("tip error vs truth", "segments", "skill reach", "object placed"):
        assert row in text, text
    learned = json.loads((tmp_path / "process" / "summary.json").read_text())
    assert learned["accuracy"]["median_mm"] <= 10
    assert (tmp_path / "process" / "run.rrd").stat().st_size > 0
    _check(tmp_path / "execute", figures, " --fast")


def test_demo_over_zenoh(tmp_path, figures):
    """Sim process + daemon paced to the recording + execute on that sim."""
    env = dict(os.environ, LFD_RUNS_DIR=str(tmp_path / "unused"))
    p = subprocess.run([sys.executable, "-m", "lfd_daemon", "demo", "--out", str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    sessions = [d for d in tmp_path.iterdir() if d.name != "execute"]
    assert len(sessions) == 1 and str(sessions[0]) in p.stdout
    learned = json.loads((sessions[0] / "summary.json").read_text())
    tele = learned["teleop"]
    assert tele["targets_sent"] > 80 and tele["robot_rejected"] == 0 and tele["robot_states"] > 0
    assert set(learned["skills"]) >= {"reach", "move", "position"}
    assert (sessions[0] / "run.rrd").stat().st_size > 0
    s = _check(tmp_path / "execute", figures, " over Zenoh")
    assert "object placed" in p.stdout and f"{s['object_error_m'] * 1e3:.1f} mm" in p.stdout
    assert not (tmp_path / "unused").exists()  # --out, not paths.runs_dir
