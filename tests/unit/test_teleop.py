"""The teleop mapping: C → W with T_base_camera, targets only while tracked, gripper latch."""

from __future__ import annotations

import math

import numpy as np

from lfd_daemon.config import load_config
from lfd_daemon.messages import HandState, TargetKind
from lfd_daemon.teleop import Gripper, TeleopMapper, to_base
from lfd_daemon.transport.codec import decode_target, encode_target

T = np.asarray(load_config(None).calibration.T_base_camera, dtype=float)
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _state(pos, vel, valid: bool = True) -> HandState:
    return HandState(7, 1.25, valid, np.asarray(pos, float), np.asarray(vel, float),
                     np.zeros((21, 3)), False)


def test_to_base_matches_the_homogeneous_transform():
    rng = np.random.default_rng(0)
    for _ in range(20):
        p, v = rng.normal(size=3), rng.normal(size=3)
        pw, vw = to_base(T, p, v)
        np.testing.assert_allclose(pw, (T @ np.r_[p, 1.0])[:3], atol=1e-12)
        np.testing.assert_allclose(vw, T[:3, :3] @ v, atol=1e-12)  # no translation on velocity


def test_default_calibration_axes():
    # camera forward (z) → base x, camera right (x) → base -y, camera down (y) → base -z
    pw, vw = to_base(T, np.array([0.0, 0.0, 0.65]), np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(pw, [0.5, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(vw, [0.3, -0.1, -0.2], atol=1e-12)


def test_target_carries_pose_velocity_and_survives_the_codec():
    m = TeleopMapper(T, DOWN)
    tg = m.target(_state([0.01, -0.02, 0.6], [0.1, 0.0, -0.2]), seq=5, t_sent=3.5,
                  gripper_width=0.0)
    assert tg is not None and tg.kind == TargetKind.POSE and tg.seq == 5
    back = decode_target(encode_target(tg))
    np.testing.assert_allclose(back.position, [0.45, -0.01, 0.32], atol=1e-12)
    np.testing.assert_allclose(back.velocity, [-0.2, -0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(back.quat_wxyz, DOWN)
    assert back.gripper_width == 0.0 and back.t_sent == 3.5


def test_no_target_without_a_track():
    m = TeleopMapper(T, DOWN)
    assert m.target(_state([np.nan] * 3, [np.nan] * 3, valid=False), 1, 0.0) is None
    assert m.target(_state([0.0, 0.0, np.nan], [0.0] * 3, valid=True), 1, 0.0) is None


def test_gripper_width_unchanged_until_a_keyword():
    g = Gripper(open_m=0.08)
    w = math.nan
    tg = TeleopMapper(T, DOWN).target(_state([0, 0, 0.6], [0, 0, 0]), 1, 0.0, w)
    assert tg is not None and math.isnan(tg.gripper_width)
    w = g.after("grasp", w)
    assert w == 0.0
    assert g.after("something", w) == 0.0
    w = g.after("release", w)
    assert w == 0.08
