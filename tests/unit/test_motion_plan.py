"""The plan of `execute --motion` (pure): approach within the limits, the motion, hold."""

from __future__ import annotations

import numpy as np

from lfd_daemon.execution.motion import HOLD_S, approach_duration, at_times, due, plan_motion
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
    plan = plan_motion(_skill(), at, start, goal, max_speed=1.0, max_accel=4.0)
    labels = list(plan.phase)
    assert [p for i, p in enumerate(labels) if i == 0 or p != labels[i - 1]] == [
        "approach", "motion", "hold"]
    assert np.all(np.diff(plan.t) > 0)
    assert np.diff(plan.t).max() <= 0.01 + 1e-9  # 100 Hz (a rollout keeps its end)
    app = plan.phase == "approach"
    speed = np.linalg.norm(plan.vel[app], axis=1)
    assert speed.max() <= 0.5 * 1.001  # half the limits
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


def test_a_far_goal_is_slowed_to_the_limits_with_its_shape():
    from lfd_daemon.execution.motion import MOTION_LIMIT_FRACTION, within_limits
    from lfd_daemon.skills.shape import shape_error

    sk = _skill()
    start = np.array([0.35, -0.3, 0.2])
    near, far = np.array([0.45, -0.2, 0.2]), np.array([0.6, 0.3, 0.45])
    ro_near = within_limits(sk, start, near, 1.0, 4.0)
    assert ro_near.t_s.size == sk.rollout(start, near).t_s.size  # slow enough already
    fast = sk.rollout(start, far)
    assert np.linalg.norm(fast.vel, axis=1).max() > 1.0  # the demonstrated duration is too fast
    ro = within_limits(sk, start, far, MOTION_LIMIT_FRACTION, MOTION_LIMIT_FRACTION * 4.0)
    v = np.linalg.norm(ro.vel, axis=1).max()
    a = np.linalg.norm(np.gradient(ro.vel, ro.t_s, axis=0), axis=1).max()
    assert v <= MOTION_LIMIT_FRACTION * 1.01 and a <= MOTION_LIMIT_FRACTION * 4.0 * 1.05
    assert shape_error(ro.pos, fast.pos) < 5e-3  # slower, the same path


def test_a_target_is_due_once_the_robot_is_within_the_lead_of_its_time():
    t = np.arange(5) * 0.01  # 0, 10, ... 40 ms
    assert due(t, -0.001, 0.0) == 0
    assert due(t, 0.0, 0.0) == 1
    assert due(t, 0.017, 0.004) == 3  # 20 ms is reached before a target sent now arrives
    assert due(t, 0.015, 0.004) == 2
    assert due(t, 1.0, 0.004) == 5


def test_the_tcp_at_a_plan_time_is_interpolated_between_the_robot_states():
    ts = np.array([0.0, 0.004, 0.008])
    ee = np.array([[0.0, 0.0, 0.0], [0.004, 0.0, 1.0], [0.008, 0.0, 1.0]])
    got = at_times(np.array([-0.1, 0.002, 0.006, 0.5]), ts, ee)
    np.testing.assert_allclose(got, [[0, 0, 0], [0.002, 0, 0.5], [0.006, 0, 1], [0.008, 0, 1]])
