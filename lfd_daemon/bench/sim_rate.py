"""Sim steps per second with the impedance controller on, pinned to one core (goal ≥ 10,000).

The arm tracks 30 Hz minimum-jerk targets back and forth across the workspace (0.3 m at
0.5 m/s peak), so every part of the loop runs: gate, Hermite, limits, Λ at 250 Hz, MuJoCo.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator

import numpy as np

from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import load_config
from lfd_daemon.robot.drive import Driver
from lfd_daemon.robot.sim import PandaSim

START = np.array([0.35, -0.15, 0.45])
LEG = np.array([0.2, 0.2, -0.1])  # 0.3 m
DURATION_S = 1.875 * 0.3 / 0.5


@contextlib.contextmanager
def _one_core() -> Iterator[None]:
    """Pin this process to one core for the duration (Linux), then restore."""
    if not hasattr(os, "sched_setaffinity"):
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(before)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def run_benchmarks() -> list[Figure]:
    cfg = load_config().robot
    sim = PandaSim(cfg)
    quat = np.asarray(cfg.gripper_down_quat_wxyz, dtype=float)
    drv = Driver(sim)
    drv.move(START, 1.0, quat, settle_s=0.2, record=False)
    with _one_core():
        rates = []
        for k in range(6):  # 6 legs of 1.125 s
            goal = START + (LEG if k % 2 == 0 else np.zeros(3))
            n = round(DURATION_S / sim.dt)
            t0 = time.perf_counter()
            drv.move(goal, DURATION_S, quat, record=False)
            rates.append(n / (time.perf_counter() - t0))
    tr = drv.move(START + LEG, DURATION_S, quat, settle_s=0.3)
    err = np.linalg.norm(tr.path - tr.x_tcp, axis=1)
    return [Figure.of("sim_steps_per_s", "1/s", rates),
            Figure.of("sim_real_time_factor", "x", [r * sim.dt for r in rates]),
            Figure.of("tracking_rms_mm", "mm", [float(np.sqrt(np.mean(err**2)) * 1e3)])]
