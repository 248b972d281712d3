"""`run` records each frame (Rerun, run files, learning) in an ordered worker thread, so a
slow recording step, such as a release's learning and saving (100-250 ms beside MediaPipe),
holds up neither the next frames' tracking and targets nor their recording (daemon/live.py).
The real daemon shell on the demo recording, paced in real time, with one frame's recording
stalled."""

from __future__ import annotations

import asyncio
import dataclasses
import time

import numpy as np

from lfd_daemon.config import load_config
from lfd_daemon.daemon.live import LiveRun, RunOptions
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.session import Session, Tracked
from lfd_daemon.session.runfiles import read_trajectory
from lfd_daemon.transport.keys import Keys

from .daemon_run import DEMO, write_config

STALL_S = 0.5
STALLED_FRAME = 40


def test_a_stalled_recording_step_delays_no_tracking_and_loses_no_frame(tmp_path, monkeypatch,
                                                                        figures):
    tracked_at: list[tuple[int, float]] = []  # frame index, monotonic time
    recorded: list[int] = []
    track, record = Session.track_frame, Session.record_frame

    def timed_track(self: Session, *args: object) -> Tracked:
        tracked_at.append((args[0].index, time.monotonic()))  # type: ignore[attr-defined]
        return track(self, *args)

    def stalled_record(self: Session, tr: Tracked) -> None:
        if tr.frame.index == STALLED_FRAME:
            time.sleep(STALL_S)
        record(self, tr)
        recorded.append(tr.frame.index)

    monkeypatch.setattr(Session, "track_frame", timed_track)
    monkeypatch.setattr(Session, "record_frame", stalled_record)
    cfg = load_config(write_config(tmp_path, free_tcp_endpoint()))
    cfg = dataclasses.replace(cfg, paths=dataclasses.replace(cfg.paths,
                                                             runs_dir=str(tmp_path / "runs")))
    lr = LiveRun(cfg, RunOptions(str(DEMO), mode="learn"), Keys(cfg.zenoh.prefix,
                                                               cfg.zenoh.robot))
    summary = asyncio.run(lr.main(None))
    assert summary is not None
    index, t = np.array(tracked_at).T
    gaps = np.diff(t)
    # the frames tracked while the stalled one was recorded: the stall alone would make 0.5 s
    during = (index[1:] > STALLED_FRAME) & (index[1:] <= STALLED_FRAME + 15)
    gap_s = float(gaps[during].max())
    figures.record(f"run: longest gap between tracked frames during a {STALL_S} s "
                   "recording stall", gap_s, "s", "< 0.3")
    figures.record("run: longest gap between tracked frames, whole run", float(gaps.max()), "s")
    figures.record("run: frames dropped with the stall", summary.drops, "frames")
    figures.record("run: Rerun frames dropped with the stall", summary.rerun_frames_dropped,
                   "frames")
    assert STALLED_FRAME in recorded
    assert gap_s < 0.3
    # every tracked frame was recorded, in order, and is in the run files
    assert recorded == sorted(recorded) and len(recorded) == len(tracked_at) == summary.frames
    assert len(read_trajectory(lr.out / "trajectory.csv")) == summary.frames
    assert summary.segments == {"reach": 1, "grasp": 1, "move": 1, "position": 1, "release": 1}
