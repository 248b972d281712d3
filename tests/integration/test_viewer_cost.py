"""What the viewer costs: the daemon main loop's share of logging per frame (benchmark) and
the size of a 10-minute 30 fps session's .rrd, extrapolated from a measured 20 s one.

A session here is the logging of a live `both` run without the perception: real 640×480
RGB-D frames (the shared hrt1 recording, cycled), a hand in every frame but one in twenty,
the robot's 250 Hz state stream (`zenoh.state_hz`) through `RobotLog`, and the status panel.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from lfd_daemon.config import load_config
from lfd_daemon.daemon.sinks import SinkSpec, open_sinks
from lfd_daemon.daemon.workers import LatestWorker
from lfd_daemon.logging_rerun.logger import RunLogger
from lfd_daemon.logging_rerun.robot import SESSION_JOINT_HZ, RobotLog, RobotSample
from lfd_daemon.messages import Frame, HandObservation, HandState, Intrinsics

FPS = 30.0
STATE_HZ = 250.0
SESSION_S = 600.0
LIMIT_MB = 300.0
Q_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _frames(shared: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    d = shared / "rgbd" / "hrt1_task_1"
    rgb = sorted((d / "rgb").iterdir())
    depth = sorted((d / "depth").iterdir())
    return [(cv2.imread(str(c)), cv2.imread(str(z), cv2.IMREAD_UNCHANGED).astype(np.float32)
             / 1000.0) for c, z in zip(rgb, depth, strict=True)]


def _hand(i: int, t: float, rng: np.random.Generator) -> tuple[HandObservation, HandState,
                                                                  np.ndarray]:
    detected = i % 20 != 19
    centre = np.array([320 + 80 * np.sin(t), 260 + 40 * np.cos(0.7 * t)])
    px = centre + rng.normal(0, 25, (21, 2))
    xyz = np.c_[(px - (320, 240)) * 0.5 / 600, np.full(21, 0.5)] + rng.normal(0, 0.002, (21, 3))
    obs = HandObservation(i, t, detected, px, xyz, xyz, 0.9, 1, "depth", np.full(21, 0.003))
    state = HandState(i, t, True, xyz[8], np.array([0.1 * np.cos(t), 0.0, 0.0]), xyz, False)
    return obs, state, xyz[8] + rng.normal(0, 0.002, 3)


def _samples(t0: float, t1: float) -> list[RobotSample]:
    ts = np.arange(np.ceil(t0 * STATE_HZ), np.ceil(t1 * STATE_HZ)) / STATE_HZ
    out = []
    for t in ts:
        q = Q_HOME + 0.2 * np.sin(0.5 * t + np.arange(7))
        ee = np.array([0.4 + 0.1 * np.sin(0.5 * t), 0.1 * np.cos(0.5 * t), 0.3])
        out.append(RobotSample(float(t), q, 0.04, 5 * np.sin(t + np.arange(7)), ee,
                               ee + 0.003, None))
    return out


def _session(shared: Path, rrd: Path, seconds: float, *, threaded: bool) -> list[float]:
    """Log `seconds` of a session; the main loop's time per frame (s). `open_sinks` sets the
    GIL switch interval for the process; it is put back afterwards."""
    switch = sys.getswitchinterval()
    cfg = load_config(None)
    frames = _frames(shared)
    k = Intrinsics(615.0, 615.0, 320.0, 240.0, 640, 480)
    rng = np.random.default_rng(7)
    rec = open_sinks(rrd, SinkSpec("save"), kind="both")  # as the daemon opens its file
    logger = RunLogger(rec, cfg.rerun, kind="both")
    logger.log_static(np.asarray(cfg.calibration.T_base_camera))
    robot = RobotLog(rec, joint_hz=SESSION_JOINT_HZ).start()
    errors: list[BaseException] = []
    worker = (LatestWorker(lambda item: logger.log_frame(*item), "rerun-frames", errors.append)
              if threaded else None)
    costs = []
    wall0 = time.monotonic()
    for i in range(int(seconds * FPS)):
        t = i / FPS
        time.sleep(max(0.0, wall0 + t - time.monotonic()))  # paced: real batching
        color, depth = frames[i % len(frames)]
        item = (Frame(i, t, color, "bgr", depth, k), *_hand(i, t, rng))
        samples = _samples(t - 1 / FPS, t)
        t_start = time.perf_counter()
        # the main loop's part: hand the frame to the logging thread, queue the robot
        # states that came since the last frame, update the status
        if worker is not None:
            worker.put(item)
        else:
            logger.log_frame(*item)
        for s in samples:
            robot.add(s)
        logger.status.set(t, latency_p95_ms=40.0 + i % 7, drops=i // 100)
        costs.append(time.perf_counter() - t_start)
    if worker is not None:
        worker.close()
    robot.close()
    rec.flush()
    sys.setswitchinterval(switch)
    assert not errors  # the frame logging thread ran to the end
    return costs


@pytest.mark.bench
def test_logging_cost_on_the_main_loop(shared, tmp_path, figures):
    costs = np.array(_session(shared, tmp_path / "run.rrd", 10.0, threaded=True))
    p95_ms = float(np.percentile(costs, 95)) * 1e3
    figures.record("main-loop logging per frame p95", p95_ms, "ms", "<= 1")
    figures.record("main-loop logging per frame p50", float(np.median(costs)) * 1e3, "ms")
    assert p95_ms <= 1.0


def test_a_ten_minute_session_file_stays_small(shared, tmp_path, figures):
    measured_s = 20.0
    rrd = tmp_path / "run.rrd"
    _session(shared, rrd, measured_s, threaded=False)  # every frame logged, none dropped
    mb = rrd.stat().st_size / 1e6 * SESSION_S / measured_s
    figures.record("10-min 30 fps session .rrd (from 20 s)", mb, "MB", f"< {LIMIT_MB:.0f}")
    assert mb < LIMIT_MB
