"""The 1 kHz loop on the MuJoCo Panda: tracking, disturbances, deadman, limits, gripper.

Tracking error is ‖x_path(t) − x_tcp(t)‖ at every control step, x_path being the stated
minimum-jerk path (DESIGN.md), not the loop's own reference.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from lfd_daemon.config import RobotConfig
from lfd_daemon.errors import ConfigError
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.drive import Driver
from lfd_daemon.robot.sim import PandaSim

CFG = RobotConfig()
DOWN = np.array(CFG.gripper_down_quat_wxyz)
DT = 0.001
PEAK_MPS = 0.5
LENGTH_M = 0.3
DURATION_S = 1.875 * LENGTH_M / PEAK_MPS  # minimum jerk: peak speed 1.875·L/T


START = np.array([0.35, -0.15, 0.45])


def _settled() -> tuple[PandaSim, Driver]:
    """A sim that has moved from home to START and rested there."""
    sim = PandaSim(CFG)
    drv = Driver(sim)
    drv.move(START, 1.0, DOWN, settle_s=0.3, record=False)
    return sim, drv


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


# from START: sideways, down, and a diagonal forward, across and down; all in the box
DIRECTIONS = {
    "sideways": np.array([0.0, 1.0, 0.0]),
    "down": np.array([0.0, 0.0, -1.0]),
    "diagonal": np.array([2.0, 2.0, -1.0]) / 3.0,
}


@pytest.mark.parametrize("name", list(DIRECTIONS))
def test_tracks_a_30hz_minimum_jerk_path_within_limits(name: str, figures) -> None:
    sim, drv = _settled()
    goal = sim.x_ref + LENGTH_M * DIRECTIONS[name]
    tr = drv.move(goal, DURATION_S, DOWN, settle_s=0.3)
    speed = np.linalg.norm(np.diff(tr.path, axis=0), axis=1) / DT
    assert abs(speed.max() - PEAK_MPS) < 1e-3
    err = np.linalg.norm(tr.path - tr.x_tcp, axis=1)
    tau_ratio = float(np.max(np.abs(tr.tau) / sim.idx.tau_max))
    q_margin = float(min((tr.q - sim.idx.q_min).min(), (sim.idx.q_max - tr.q).min()))
    figures.record(f"{name}_rms", _rms(err) * 1e3, "mm", "<= 5")
    figures.record(f"{name}_max", err.max() * 1e3, "mm", "<= 15")
    figures.record(f"{name}_tau_peak_of_limit", tau_ratio, "", "< 1")
    figures.record(f"{name}_joint_limit_margin", q_margin, "rad", "> 0")
    assert _rms(err) <= 0.005
    assert err.max() <= 0.015
    assert tau_ratio < 1.0  # the clip to the motor limits never had to act
    assert q_margin > 0.0
    assert np.linalg.norm(tr.x_tcp[-1] - goal) < 0.002


def test_tracking_survives_10ms_of_delivery_jitter(figures) -> None:
    """Each target arrives 0-10 ms late (uniform; a loaded daemon host over Zenoh): the loop
    places it by its send time, so the path does not shake."""
    sim = PandaSim(CFG)
    drv = Driver(sim, jitter_s=0.01, seed=6)
    drv.move(START, 1.0, DOWN, settle_s=0.3, record=False)
    tr = drv.move(sim.x_ref + LENGTH_M * DIRECTIONS["diagonal"], DURATION_S, DOWN, settle_s=0.3)
    err = np.linalg.norm(tr.path - tr.x_tcp, axis=1)
    figures.record("jitter10ms_rms", _rms(err) * 1e3, "mm", "<= 5")
    figures.record("jitter10ms_max", err.max() * 1e3, "mm", "<= 15")
    assert _rms(err) <= 0.005 and err.max() <= 0.015
    assert sim.gate.dropped == 0


def test_unmodelled_half_kilo_payload_steady_state(figures) -> None:
    sim, drv = _settled()
    sim.attach_payload(0.5)
    goal = sim.x_ref + LENGTH_M * DIRECTIONS["diagonal"]
    tr = drv.move(goal, DURATION_S, DOWN, settle_s=1.5)
    steady = np.linalg.norm(tr.x_tcp[-200:] - goal, axis=1).mean()
    err = np.linalg.norm(tr.path - tr.x_tcp, axis=1)
    figures.record("payload_steady_state", steady * 1e3, "mm", "<= 5")
    figures.record("payload_tracking_rms", _rms(err) * 1e3, "mm")
    # the physics carries it: gravity alone would sag it 0.5·9.81/1500 = 3.3 mm
    assert 0.002 < steady <= 0.005
    assert float(np.max(np.abs(tr.tau) / sim.idx.tau_max)) < 1.0


@pytest.mark.parametrize("force", [(20.0, 0.0, 0.0), (0.0, 20.0, 0.0), (0.0, 0.0, -20.0)])
def test_20n_push_for_100ms_recovers_within_2mm_in_half_a_second(force, figures) -> None:
    sim, drv = _settled()
    x0 = sim.x_ref.copy()
    sim.apply_external_force(np.array(force), 0.1)
    tr = drv.move(x0, 1e-3, DOWN, settle_s=1.0)
    t = tr.t - tr.t[0]  # from the start of the push
    err = np.linalg.norm(tr.x_tcp - x0, axis=1)
    out = np.nonzero(err > 0.002)[0]
    t_back = float(t[out[-1]] + DT) if out.size else 0.0
    axis = "xyz"[int(np.argmax(np.abs(force)))]
    figures.record(f"push_{axis}_peak", err.max() * 1e3, "mm")
    figures.record(f"push_{axis}_back_within_2mm_after", t_back, "s", "<= 0.5")
    assert err.max() > 0.003  # the push did move it
    assert t_back <= 0.5


@pytest.mark.parametrize("name", list(DIRECTIONS))
def test_deadman_decelerates_within_the_limit_and_holds(name: str, figures) -> None:
    sim, drv = _settled()
    x0 = sim.x_ref.copy()
    t_stop = 0.55  # targets stop near peak speed (0.5 m/s at 0.5625 s)
    tr = drv.move(x0 + LENGTH_M * DIRECTIONS[name], DURATION_S, DOWN, settle_s=0.5,
                  stop_after_s=t_stop)
    t = tr.t - tr.t[0]
    v_ref = np.diff(tr.x_ref, axis=0) / DT
    a_ref = np.linalg.norm(np.diff(v_ref, axis=0), axis=1) / DT
    v_tcp = np.diff(tr.x_tcp, axis=0) / DT
    box = np.ones(10) / 10  # 10 ms means of the velocity: no 1 ms integration ripple
    v_tcp_mean = np.stack([np.convolve(v_tcp[:, i], box, "valid") for i in range(3)], axis=1)
    a_tcp = np.linalg.norm(np.diff(v_tcp_mean, axis=0), axis=1) / DT
    t_dead = t_stop + CFG.deadman_s
    braking = t[2:] > t_dead
    tag = f"deadman_{name}"
    a_brake = CFG.brake_accel_fraction * CFG.max_accel_mps2
    figures.record(f"{tag}_speed_at_trigger", np.linalg.norm(v_ref[int(t_dead / DT)]), "m/s")
    figures.record(f"{tag}_ref_decel_peak", a_ref[braking].max(), "m/s²", f"<= {a_brake:g}")
    figures.record(f"{tag}_tcp_decel_peak", a_tcp.max(), "m/s²", f"<= {CFG.max_accel_mps2}")
    assert np.linalg.norm(v_ref[int(t_dead / DT) - 5]) > 0.45  # it was still moving fast
    assert a_ref.max() <= a_brake + 1e-6  # the commanded deceleration
    assert a_ref[braking].max() >= a_brake - 1e-6  # at the braking limit
    assert a_tcp.max() <= CFG.max_accel_mps2  # and the arm's own, tracking it
    assert sim.holding
    # 1 s after the stream stopped: moved < 1 mm over the last 0.5 s
    last = (t >= t_stop + 0.5) & (t <= t_stop + 1.0)
    moved = float(np.linalg.norm(np.ptp(tr.x_tcp[last], axis=0)))
    figures.record(f"{tag}_moved_last_0.5s", moved * 1e3, "mm", "< 1")
    assert moved < 0.001


LO, HI = np.asarray(CFG.workspace_min_m), np.asarray(CFG.workspace_max_m)
WIDE = dataclasses.replace(CFG, workspace_min_m=(0.2, -0.5, 0.015), workspace_max_m=(0.8, 0.5, 0.7))


@pytest.mark.parametrize(
    ("cfg", "corner", "reachable"),
    [
        (CFG, (LO[0], LO[1], LO[2]), True),  # close to the base, low
        (CFG, (HI[0], HI[1], LO[2]), True),
        (CFG, (HI[0], LO[1], HI[2]), True),
        (CFG, (LO[0], HI[1], HI[2]), True),
        (WIDE, (0.8, 0.5, 0.015), False),  # beyond the arm's reach: stretched, singular
        (WIDE, (0.8, -0.5, 0.7), False),
        (WIDE, (0.2, 0.0, 0.015), False),  # too close to the base: elbow folded to its limit
    ],
)
def test_workspace_corners_keep_joints_inside_their_limits(cfg, corner, reachable,
                                                           figures) -> None:
    """Targets 5 cm beyond a corner of the box: the reference is clamped to the corner; the
    default box is reachable; an unreachable one stretches the arm, and the saturated pose
    error, the capped task inertia and the joint-limit springs keep every joint inside."""
    sim = PandaSim(cfg)
    drv = Driver(sim)
    drv.move(sim.x_ref, 0.3, DOWN, record=False)
    corner = np.array(corner)
    beyond = corner + 0.05 * np.sign(corner - [0.4, 0.0, 0.25])
    tr = drv.move(beyond, 1.5, DOWN, settle_s=1.0)
    lo, hi = np.asarray(cfg.workspace_min_m), np.asarray(cfg.workspace_max_m)
    assert np.all(tr.x_ref >= lo - 1e-12) and np.all(tr.x_ref <= hi + 1e-12)
    np.testing.assert_allclose(tr.x_ref[-1], corner, atol=1e-6)  # braked by the TCP: within 1 µm
    margin = float(min((tr.q - sim.idx.q_min).min(), (sim.idx.q_max - tr.q).min()))
    err = float(np.linalg.norm(tr.x_tcp[-1] - corner))
    label = "_".join(f"{c:g}" for c in corner)
    figures.record(f"corner_{label}_joint_limit_margin", margin, "rad", "> 0")
    figures.record(f"corner_{label}_error", err * 1e3, "mm", "<= 2" if reachable else "")
    assert margin > 0.0
    assert np.all(np.isfinite(tr.x_tcp))
    assert (err <= 0.002) == reachable


def test_bad_targets_are_counted_and_leave_the_robot_alone() -> None:
    sim, drv = _settled()
    x0 = sim.x_tcp.copy()
    before = sim.gate.accepted
    seq = drv.seq
    bad = [
        Target(seq + 1, sim.t, TargetKind.POSE, np.array([0.5, math.nan, 0.3]), DOWN,
               np.zeros(3), math.nan),
        Target(seq + 2, sim.t, TargetKind.POSE, np.array([3.0, 0.0, 0.3]), DOWN,
               np.zeros(3), math.nan),
        Target(seq + 3, sim.t, 42, x0, DOWN, np.zeros(3), math.nan),
    ]
    assert not any(sim.submit(b, sim.t) for b in bad)
    late = Target(seq + 4, sim.t, TargetKind.POSE, x0 + 0.1, DOWN, np.zeros(3), math.nan)
    assert not sim.submit(late, sim.t - 0.5)
    sim.step(300)
    assert (sim.gate.rejected, sim.gate.dropped, sim.gate.accepted) == (3, 1, before)
    assert np.linalg.norm(sim.x_tcp - x0) < 1e-4
    s = sim.state()
    assert (s.rejected, s.dropped, s.last_seq) == (3, 1, seq)


def test_gripper_closes_on_the_object_and_opens(figures) -> None:
    sim = PandaSim(CFG)
    sim.reset(object_pos=np.array([0.45, 0.05]))
    drv = Driver(sim)
    obj = sim.object_position()
    assert abs(obj[2] - 0.02) < 1e-9
    above = obj + [0.0, 0.0, 0.1]
    drv.move(above, 1.0, DOWN, settle_s=0.2, record=False)
    drv.move(obj, 0.8, DOWN, settle_s=0.3, record=False)
    drv.move(obj, 1e-3, DOWN, gripper_width=0.0, settle_s=1.0, record=False)
    width = sim.gripper_width()
    figures.record("grasp_width", width * 1e3, "mm", "≈ 40 (the box)")
    assert 0.036 < width < 0.042  # stopped by the 4 cm box, not closed
    drv.move(above, 1.0, DOWN, settle_s=0.5, record=False)
    lifted = sim.object_position()
    assert lifted[2] > 0.02 + 0.08  # it came along
    drv.move(obj + [0.0, 0.0, 0.005], 1.0, DOWN, gripper_width=CFG.gripper_max_width_m,
             settle_s=1.0, record=False)
    assert sim.gripper_width() > 0.075
    drv.move(above, 1.0, DOWN, settle_s=0.3, record=False)
    assert abs(sim.object_position()[2] - 0.02) < 2e-3  # released on the table
    # HOLD stops the stream at once; GRIPPER changes only the width
    drv.seq += 1
    assert sim.submit(Target(drv.seq, sim.t, TargetKind.HOLD, np.zeros(3), DOWN, np.zeros(3),
                             math.nan), sim.t)
    assert sim.holding


def test_reset_places_the_object_and_rejects_nonsense() -> None:
    sim = PandaSim(CFG)
    sim.reset(object_pos=np.array([0.6, -0.1, 0.02]))
    np.testing.assert_allclose(sim.object_position(), [0.6, -0.1, 0.02])
    with pytest.raises(ValueError, match="object position"):
        sim.reset(object_pos=np.array([0.6, math.inf]))


def test_reset_lays_the_box_turned_and_it_stays_so() -> None:
    """The 8 x 4 cm box at a yaw: it lies flat and keeps that yaw while the arm holds."""
    sim = PandaSim(CFG)
    sim.reset(object_pos=np.array([0.55, 0.05, 0.02]), object_yaw_rad=math.radians(30.0))
    sim.step(500)
    pose = sim.object_pose()
    np.testing.assert_allclose(pose[:3], [0.55, 0.05, 0.02], atol=1e-3)
    w, z = pose[3], pose[6]
    assert abs(math.degrees(2 * math.atan2(z, w)) - 30.0) < 0.1
    assert abs(pose[4]) < 1e-3 and abs(pose[5]) < 1e-3  # flat on the table
    for bad in (math.nan, math.inf, 100.0):
        with pytest.raises(ValueError, match="object yaw"):
            sim.reset(object_yaw_rad=bad)


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        (dict(max_accel_mps2=0.0), "robot.max_accel_mps2 = 0.0: must be in (0, 13]"),
        (dict(joint_limit_margin_rad=-0.1), "robot.joint_limit_margin_rad = -0.1: must be in [0,"),
        (dict(workspace_min_m=(0.3, 0.4, 0.015)), "must be below workspace_max_m"),
        (dict(home_q=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)), "within the joint limits"),
        (dict(gripper_max_width_m=0.1), "robot.gripper_max_width_m = 0.1: must be in (0, 0.08]"),
        (dict(workspace_min_m=(0.4, -0.35, 0.015)), "home pose's TCP"),
    ],
)
def test_a_config_the_loop_cannot_run_with_is_refused(fields: dict, reason: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(reason)):
        PandaSim(dataclasses.replace(CFG, **fields))


FACES = {"y_max": (1, 1.0), "x_max": (0, 1.0), "floor": (2, -1.0)}


@pytest.mark.parametrize("speed", [0.25, 0.5, 1.0, 3.0])
@pytest.mark.parametrize("face", list(FACES))
def test_a_stream_moving_out_across_a_face_stops_the_tcp_at_it(face: str, speed: float,
                                                               figures) -> None:
    """30 Hz targets at `speed` (3 m/s: above the 1 m/s speed limit, below the 3 m/s the sim
    accepts) from START out through a face to 9 cm beyond it (inside the reject margin), then
    held there: the reference brakes before the face, so the TCP overshoots it by ≤ 2 mm
    (a reference clamped at the face overshot by 4-15 mm at 0.25-0.5 m/s)."""
    axis, sign = FACES[face]
    sim, drv = _settled()
    boundary = (HI if sign > 0 else LO)[axis]
    p0 = sim.x_ref.copy()
    end = boundary + sign * 0.09
    seq, k, worst = drv.seq, 0, -math.inf
    t0 = sim.t
    for _ in range(4000):
        if sim.t - t0 >= k / 30.0 - 1e-9:
            p, v = p0.copy(), np.zeros(3)
            p[axis] += sign * speed * k / 30.0
            v[axis] = sign * speed
            if sign * (p[axis] - end) > 0:
                p[axis], v[axis] = end, 0.0
            seq, k = seq + 1, k + 1
            assert sim.submit(Target(seq, sim.t, TargetKind.POSE, p, DOWN, v, math.nan), sim.t)
        sim.step(1)
        worst = max(worst, sign * (sim.x_tcp[axis] - boundary))
        assert np.all(sim.x_ref >= LO - 1e-12) and np.all(sim.x_ref <= HI + 1e-12)
    figures.record(f"{face}_{speed:g}mps_tcp_overshoot", worst * 1e3, "mm", "<= 2")
    assert worst <= 0.002
    assert abs(sim.x_tcp[axis] - boundary) < 0.001  # and it does reach the face


def test_one_forged_sequence_number_does_not_lock_the_stream_out() -> None:
    """A target with seq 2^64−1 amid a 30 Hz stream is rejected and counted; every later
    target of the stream is accepted (adopted, it made them look old for the deadman's 0.2 s)."""
    sim, drv = _settled()
    goal = sim.x_ref + np.array([0.0, 0.1, 0.0])
    drv.move(goal, 0.3, DOWN, record=False)
    forged = Target(2**64 - 1, sim.t, TargetKind.POSE, goal, DOWN, np.zeros(3), math.nan)
    assert not sim.submit(forged, sim.t)
    accepted, rejected = sim.gate.accepted, sim.gate.rejected
    tr = drv.move(goal - [0.0, 0.1, 0.0], 0.5, DOWN, settle_s=0.2)
    n_sent = round(0.7 * 30)
    assert sim.gate.rejected == rejected == 1
    assert sim.gate.accepted - accepted >= n_sent - 1
    assert sim.gate.dropped == 0
    assert np.linalg.norm(tr.x_tcp[-1] - tr.path[-1]) < 0.002  # it followed the stream


def test_a_target_tilted_beyond_the_limit_is_turned_back_and_counted(figures) -> None:
    """Any sender (not only the daemon's teleop clutch): a 70° tilt is reached as 45°, its yaw
    kept; a 20° tilt is reached as sent."""
    from lfd_daemon import quaternion as qt

    sim, drv = _settled()
    yaw = qt.exp(np.array([0.0, 0.0, 0.4]))
    for tilt_deg, expect_deg, clamped in ((20.0, 20.0, 0), (70.0, CFG.max_tilt_deg, 1)):
        n0 = sim.tilt_clamped
        q = qt.mul(qt.mul(qt.exp(np.array([np.radians(tilt_deg), 0.0, 0.0])), yaw), DOWN)
        drv.move(START, 0.5, q, settle_s=1.5, record=False)
        e = qt.mul(sim.state().ee_quat_wxyz, qt.conj(DOWN))
        twist, swing = qt.swing_twist(e, np.array([0.0, 0.0, 1.0]))
        figures.record(f"sim tilt {tilt_deg:g} deg reached", float(np.degrees(swing)), "deg",
                       f"~ {expect_deg:g}")
        assert abs(np.degrees(swing) - expect_deg) < 1.5
        assert abs(abs(float(twist)) - 0.4) < 0.03  # the yaw kept
        assert sim.tilt_clamped - n0 >= clamped and (clamped or sim.tilt_clamped == n0)
