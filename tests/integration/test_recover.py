"""`lfd-daemon recover` after kill -9 of a real `run` (issue 12.3): landmarks.npz and
summary.json rebuilt from the spool and the streamed files, and they parse."""

from __future__ import annotations

import json
import time

import numpy as np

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
