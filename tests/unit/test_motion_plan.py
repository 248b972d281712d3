"""The plan of `execute --motion` (pure): approach within the limits, the motion, hold."""

from __future__ import annotations

import numpy as np

from lfd_daemon.execution.motion import HOLD_S, approach_duration, plan_motion
from lfd_daemon.skills import DmpParams
from lfd_daemon.skills._resample import Demo
from lfd_daemon.skills.motion import learn_motion


def _skill():
    t = np.linspace(0, 1.5, 200)
    u = t / 1.5
    s = u**3 * (10 - 15 * u + 6 * u * u)
    pos = np.column_stack([0.3 * s, 0.05 * np.sin(2 * np.pi * s), np.zeros_like(s)])
    vel = np.gradient(pos, t, axis=0)
    return learn_motion("s", [Demo("motion", t, pos, vel, np.gradient(vel, t, axis=0))],
                        DmpParams())


def test_approach_keeps_within_the_limits_then_runs_the_motion_and_holds():
    at, start, goal = np.array([0.3, 0.0, 0.5]), np.array([0.35, -0.2, 0.2]), np.array(
        [0.55, 0.2, 0.35])
    plan = plan_motion(_skill(), at, start, goal, max_speed=0.5, max_accel=2.0)
    labels = list(plan.phase)
    assert [p for i, p in enumerate(labels) if i == 0 or p != labels[i - 1]] == [
        "approach", "motion", "hold"]
    assert np.all(np.diff(plan.t) > 0)
    assert np.abs(np.diff(plan.t) - 0.01).max() < 1e-9  # one target stream, no seams
    app = plan.phase == "approach"
    speed = np.linalg.norm(plan.vel[app], axis=1)
    assert speed.max() <= 0.5 * 1.001
    acc = np.linalg.norm(np.gradient(plan.vel[app], plan.t[app], axis=0), axis=1)
    assert acc.max() <= 2.0 * 1.05
    np.testing.assert_allclose(plan.pos[0], at)
    np.testing.assert_allclose(plan.pos[app][-1], start, atol=1e-9)
    assert np.linalg.norm(plan.pos[-1] - goal) < 2e-3
    hold = plan.phase == "hold"
    assert np.ptp(plan.pos[hold], axis=0).max() == 0.0 and not plan.vel[hold].any()
    assert plan.t[hold][-1] - plan.t[hold][0] >= HOLD_S - 0.011
    steps = np.linalg.norm(np.diff(plan.pos, axis=0), axis=1)
    assert steps.max() < 0.01  # continuous: no jump between the pieces


def test_approach_duration():
    assert approach_duration(0.0, 1.0, 4.0) == 0.5  # a minimum, even standing
    assert approach_duration(1.0, 0.5, 100.0) == 1.875 / 0.5  # speed-bound
    assert approach_duration(1.0, 100.0, 1.0) == np.sqrt(5.774)  # acceleration-bound
