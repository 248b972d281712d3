"""The teleop mapping: C → W with T_base_camera, targets only while tracked, gripper latch,
the relative orientation (clutch, yaw/full/off, tilt limit), the pinch's width (voice, pinch,
both)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.config import TeleopConfig, load_config
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import HandState, TargetKind
from lfd_daemon.teleop import (
    Gripper,
    GripperWidth,
    OrientationClutch,
    PinchGripper,
    TeleopMapper,
    to_base,
)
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


Q_BC = qt.from_matrix(T[:3, :3])
Z = np.array([0.0, 0.0, 1.0])
HAND0_C = qt.normalize(np.array([0.9, 0.1, -0.3, 0.2]))  # some hand frame → C


def _rot(turn_w: np.ndarray | None) -> RotationOutput:
    """The filter's output for the hand turned by `turn_w` (in W's axes) since HAND0_C."""
    if turn_w is None:
        return RotationOutput(np.full(4, np.nan), np.full(3, np.nan), False, False, False)
    hand_w = qt.mul(turn_w, qt.mul(Q_BC, HAND0_C))
    return RotationOutput(qt.mul(qt.conj(Q_BC), hand_w), np.zeros(3), True, False, True)


def _about(axis, deg) -> np.ndarray:
    return qt.exp(np.radians(deg) * np.asarray(axis, float))


def _yaw_tilt_deg(q) -> tuple[float, float]:
    twist, swing = qt.swing_twist(qt.mul(q, qt.conj(DOWN)), Z)
    return float(np.degrees(twist)), float(np.degrees(swing))


def test_arming_maps_the_hand_s_orientation_to_the_gripper_s():
    for mode in ("full", "yaw", "off"):
        c = OrientationClutch(TeleopConfig(orientation=mode), T, DOWN)
        assert qt.angle(c.step(_rot(qt.exp(np.zeros(3)))), DOWN) < 1e-9, mode


def test_yaw_mode_follows_the_turn_about_base_z_only():
    c = OrientationClutch(TeleopConfig(orientation="yaw"), T, DOWN)
    c.step(_rot(_about(Z, 0)))
    yaw, tilt = _yaw_tilt_deg(c.step(_rot(_about(Z, 40))))
    assert abs(yaw - 40) < 1e-6 and tilt < 1e-6
    # a tilt of the hand (about base x) does not tilt the gripper
    yaw, tilt = _yaw_tilt_deg(c.step(_rot(qt.mul(_about([1, 0, 0], 25), _about(Z, -30)))))
    assert abs(yaw + 30) < 1e-6 and tilt < 1e-6 and c.clamped == 0


def test_full_mode_turns_with_the_hand_and_clamps_the_tilt():
    c = OrientationClutch(TeleopConfig(orientation="full", max_tilt_deg=30), T, DOWN)
    c.step(_rot(_about(Z, 0)))
    turn = qt.mul(_about([1, 0, 0], 20), _about(Z, 15))
    assert qt.angle(c.step(_rot(turn)), qt.mul(turn, DOWN)) < 1e-9  # within the limit: exact
    assert c.clamped == 0
    yaw, tilt = _yaw_tilt_deg(c.step(_rot(qt.mul(_about([0, 1, 0], 70), _about(Z, 15)))))
    assert abs(tilt - 30) < 1e-6 and abs(yaw - 15) < 1e-6 and c.clamped == 1


def test_off_mode_keeps_the_gripper_down():
    c = OrientationClutch(TeleopConfig(orientation="off"), T, DOWN)
    for deg in (0, 30, 90):
        assert qt.angle(c.step(_rot(_about([1, 1, 1], deg))), DOWN) < 1e-9


def test_a_lost_track_declutches_and_rearms_at_the_last_command():
    c = OrientationClutch(TeleopConfig(orientation="yaw"), T, DOWN)
    c.step(_rot(_about(Z, 0)))
    held = c.step(_rot(_about(Z, 50)))
    assert qt.angle(c.step(_rot(None)), held) < 1e-12  # no track: hold the last command
    assert qt.angle(c.step(_rot(_about(Z, -20))), held) < 1e-9  # re-armed: no jump
    yaw, _ = _yaw_tilt_deg(c.step(_rot(_about(Z, 0))))
    assert abs(yaw - 70) < 1e-6  # 50° then 20° more since re-arming


def _pinch(aperture_m: float, valid: bool = True, coasting: bool = False) -> HandState:
    """A hand whose thumb tip (4) and index tip (8) are `aperture_m` apart along a skew line."""
    lm = np.zeros((21, 3))
    lm[4] = [0.01, -0.02, 0.6]
    lm[8] = lm[4] + aperture_m * np.array([2.0, 1.0, -2.0]) / 3.0
    return HandState(3, 0.5, valid, lm[8], np.zeros(3), lm, coasting)


def test_pinch_maps_the_aperture_linearly_onto_the_width():
    cfg = TeleopConfig(gripper="pinch", pinch_hysteresis_m=0.0)
    p = PinchGripper(cfg, 0.08)
    assert p.step(_pinch(0.06)) == pytest.approx(0.04)  # 2-10 cm onto 0-8 cm: slope 1
    assert p.step(_pinch(0.035)) == pytest.approx(0.015)
    assert p.step(_pinch(0.01)) == 0.0 and p.step(_pinch(0.2)) == 0.08  # clipped at the ends


def test_pinch_hysteresis_holds_through_jitter_and_follows_a_move():
    p = PinchGripper(TeleopConfig(gripper="pinch", pinch_hysteresis_m=0.004), 0.08)
    held = p.step(_pinch(0.06))
    rng = np.random.default_rng(3)
    for a in 0.06 + rng.uniform(-0.0019, 0.0019, 50):  # jitter inside the band: no change
        assert p.step(_pinch(float(a))) == held
    assert p.step(_pinch(0.07)) == pytest.approx(0.05 - 0.002)  # a move: lags by half the band
    assert p.step(_pinch(0.0685)) == pytest.approx(0.048)  # back inside the band: held
    assert p.step(_pinch(0.0)) == 0.0  # closed exactly, not half a band short
    assert p.step(_pinch(0.0215)) == 0.0


def test_pinch_unseen_without_a_track_or_while_coasting():
    p = PinchGripper(TeleopConfig(gripper="pinch"), 0.08)
    assert math.isnan(p.step(_pinch(0.06, valid=False)))
    assert math.isnan(p.step(_pinch(0.06, coasting=True)))
    lm = _pinch(0.06)
    lm.landmarks[4] = np.nan  # a hand from Pose: no fingers
    assert math.isnan(p.step(lm))


def test_voice_mode_ignores_the_pinch():
    g = GripperWidth(TeleopConfig(), 0.08)  # the default: today's behaviour
    assert math.isnan(g.on_state(_pinch(0.06)))
    g.on_word("grasp")
    assert g.on_state(_pinch(0.09)) == 0.0


def test_pinch_mode_ignores_keywords_and_keeps_the_width_when_unseen():
    g = GripperWidth(TeleopConfig(gripper="pinch", pinch_hysteresis_m=0.0), 0.08)
    assert g.on_state(_pinch(0.06)) == pytest.approx(0.04)
    g.on_word("release")
    assert g.on_state(_pinch(0.05)) == pytest.approx(0.03)
    assert math.isnan(g.on_state(_pinch(0.05, valid=False)))  # lost: unchanged
    g.on_word("release")
    assert math.isnan(g.on_state(_pinch(0.05, valid=False)))


def test_both_mode_keywords_act_only_while_the_pinch_is_unseen():
    g = GripperWidth(TeleopConfig(gripper="both", pinch_hysteresis_m=0.0), 0.08)
    assert g.on_state(_pinch(0.06)) == pytest.approx(0.04)
    g.on_word("grasp")  # heard while the pinch is seen: the pinch rules
    assert g.on_state(_pinch(0.06)) == pytest.approx(0.04)
    assert math.isnan(g.on_state(_pinch(0.06, valid=False)))  # lost: unchanged ...
    g.on_word("grasp")  # ... until a keyword closes it
    assert g.on_state(_pinch(0.06, valid=False)) == 0.0
    assert g.on_state(_pinch(0.06, coasting=True)) == 0.0
    assert g.on_state(_pinch(0.07)) == pytest.approx(0.05)  # seen again: the pinch again
