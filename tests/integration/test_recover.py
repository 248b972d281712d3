"""`lfd-daemon recover` after kill -9 of a real `run` (issue 12.3): landmarks.npz and
summary.json rebuilt from the spool and the streamed files, and they parse."""

from __future__ import annotations

import json
import shutil
import time

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.logging_rerun.rrdfile import cut_at
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.session.runfiles import LANDMARK_SPOOL, read_trajectory

from .daemon_run import DEMO, Daemon, write_config


def test_recover_after_kill_9(tmp_path, capsys, figures):
    d = Daemon(tmp_path, write_config(tmp_path, free_tcp_endpoint()), "--source", str(DEMO),
               "--mode", "learn")
    out = d.session()
    time.sleep(3.5)  # after "grasp" (2.5 s): reach and its skill are streamed
    d.proc.kill()
    d.wait(10.0)
    assert not (out / "summary.json").exists() and not (out / "landmarks.npz").exists()
    assert main(["recover", str(out)]) == 0, capsys.readouterr().err
    traj = read_trajectory(out / "trajectory.csv")
    lm = np.load(out / "landmarks.npz")
    summary = json.loads((out / "summary.json").read_text())
    figures.record("recovered_frames", summary["frames"], "frames")
    figures.record("trajectory_rows_after_kill", traj.shape[0], "rows")
    assert not (out / LANDMARK_SPOOL).exists()
    assert 20 < summary["frames"] == lm["t"].shape[0] == lm["xyz"].shape[0]
    assert traj.shape[0] - summary["frames"] in (0, 1)  # at most the frame being written
    np.testing.assert_array_equal(lm["t"], traj[: summary["frames"], 0])
    assert summary["ended_by"] == "killed (recovered)"
    assert summary["segments"].get("reach") == 1
    assert summary["valid_rate"] == float(np.mean(traj[: summary["frames"], 7] == 1))
    assert cut_at(out / "run.rrd") is None  # ended where the killed writer stopped
    assert main(["recover", str(out)]) == 2  # finished now: a second recover refuses
    assert "already finished" in capsys.readouterr().err


@pytest.fixture
def killed(synthetic_runs, tmp_path):
    """A finished run as a killed one leaves it: every streamed file, no summary.json."""
    out = tmp_path / "session"
    shutil.copytree(synthetic_runs["one", "transcript"], out)
    (out / "summary.json").unlink()
    return out


def test_recover_drops_a_line_cut_off_at_the_end(killed, capsys):
    """A power loss or a full disk can cut the last line of a streamed file (kill -9 cannot:
    a line is one write). `recover` refused the whole session for the one cut row."""
    traj, voice = killed / "trajectory.csv", killed / "voice.jsonl"
    rows = traj.read_text().splitlines(keepends=True)
    words = voice.read_text().splitlines(keepends=True)
    assert len(words) == 2
    traj.write_text("".join(rows) + rows[-1][:25])
    voice.write_text(words[0] + words[1][:10])
    assert main(["recover", str(killed)]) == 0, capsys.readouterr().err
    summary = json.loads((killed / "summary.json").read_text())
    assert summary["frames"] == len(rows) - 1 and summary["voice_events"] == 1
    assert traj.read_text() == "".join(rows) and voice.read_text() == words[0]
    assert read_trajectory(traj).shape == (len(rows) - 1, 15)


@pytest.mark.parametrize(("name", "content", "fragment"), [
    ("segments.json", '[{"label": ["reach"]}]', "segments.json: expected a list of segments"),
    ("segments.json", '{"reach": 1}', "segments.json: expected a list of segments"),
    ("skills.json", '{"skills": {"reach": 3}}', "skills.json: expected 'skills'"),
    ("skills.json", '{"skills": {"reach": {"count": [1]}}}', "skills.json: expected 'skills'"),
    ("skills.json", "[]", "skills.json: expected 'skills'"),
])
def test_recover_refuses_run_files_of_the_wrong_shape(killed, capsys, name, content, fragment):
    """Each was a TypeError, AttributeError or KeyError traceback (seeded mutations of the
    files found them); the session stays as it was."""
    (killed / name).write_text(content)
    rows = (killed / "trajectory.csv").read_text()
    rc = main(["recover", str(killed)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment in err[0], err
    assert not (killed / "summary.json").exists()
    assert (killed / "trajectory.csv").read_text() == rows


def test_recover_refuses_a_time_that_is_not_finite(killed, capsys):
    """An infinite time made summary.json unwritable: a ValueError traceback, exit 1."""
    traj = killed / "trajectory.csv"
    rows = traj.read_text().splitlines(keepends=True)
    rows[-1] = "inf" + rows[-1][rows[-1].index(","):]
    traj.write_text("".join(rows))
    rc = main(["recover", str(killed)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "a finite time in every row" in err[0], err
    assert not (killed / "summary.json").exists()
