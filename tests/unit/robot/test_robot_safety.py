"""Target safety as pure math: validation, staleness, the limited reference, interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.config import RobotConfig
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.interpolation import HermiteSegment, minimum_jerk
from lfd_daemon.robot.safety import (
    OrientationShaper,
    ReferenceShaper,
    TargetGate,
    Verdict,
    check_target,
    clamp_to_box,
)

CFG = RobotConfig()
DT = 0.001
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _target(seq: int = 1, **kw) -> Target:
    base = dict(
        seq=seq, t_sent=0.0, kind=TargetKind.POSE, position=np.array([0.5, 0.0, 0.3]),
        quat_wxyz=DOWN, velocity=np.zeros(3), gripper_width=math.nan,
    )
    return Target(**{**base, **kw})


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        (dict(kind=7), "unknown kind"),
        (dict(seq=-1), "sequence"),
        (dict(t_sent=math.inf), "t_sent"),
        (dict(gripper_width=math.inf), "gripper"),
        (dict(gripper_width=0.5), "gripper width"),
        (dict(position=np.array([0.5, math.nan, 0.3])), "not finite"),
        (dict(position=np.zeros(2)), "wrong size"),
        (dict(velocity=np.array([0.0, 0.0, math.inf])), "not finite"),
        (dict(position=np.array([0.5, 0.0, -0.2])), "far outside"),
        (dict(position=np.array([0.75, 0.0, 0.3])), "far outside"),
        (dict(quat_wxyz=np.array([0.0, 2.0, 0.0, 0.0])), "unit norm"),
        (dict(velocity=np.array([4.0, 0.0, 0.0])), "too high"),
    ],
)
def test_unusable_targets_are_rejected_with_a_reason(fields: dict, reason: str) -> None:
    assert reason in check_target(_target(**fields), CFG)


def test_usable_targets_pass() -> None:
    assert check_target(_target(), CFG) is None
    # slightly outside the box is clamped later, not rejected
    assert check_target(_target(position=np.array([0.65, 0.0, 0.0])), CFG) is None
    assert check_target(_target(kind=TargetKind.GRIPPER, position=np.full(3, np.nan),
                                gripper_width=0.02), CFG) is None


def test_gate_drops_stale_and_reordered_targets_and_counts_everything() -> None:
    g = TargetGate(CFG)
    assert g.judge(_target(1), t_recv=1.0, t_now=1.0) is Verdict.ACCEPTED
    assert g.judge(_target(3), t_recv=1.01, t_now=1.01) is Verdict.ACCEPTED
    assert g.judge(_target(2), t_recv=1.02, t_now=1.02) is Verdict.DROPPED  # older seq
    assert g.judge(_target(3), t_recv=1.02, t_now=1.02) is Verdict.DROPPED  # repeated
    assert g.judge(_target(4), t_recv=0.9, t_now=1.03) is Verdict.DROPPED  # received 130 ms ago
    assert g.judge(_target(5, kind=9), t_recv=1.03, t_now=1.03) is Verdict.REJECTED
    assert g.judge(_target(6), t_recv=math.nan, t_now=1.03) is Verdict.REJECTED
    assert (g.accepted, g.dropped, g.rejected, g.last_seq) == (2, 3, 2, 3)
    # after a silence longer than the deadman a new sender may start again at 1
    assert g.judge(_target(1), t_recv=1.5, t_now=1.5) is Verdict.ACCEPTED
    assert g.last_seq == 1


def test_gate_follows_one_stream_while_it_lives() -> None:
    """Two senders whose numbers cross: before the stream ids, each target newer than the
    last was taken, so the arm went from one daemon's target to the other's and back."""
    g = TargetGate(CFG)
    t = 1.0
    for n in range(1, 40):  # a at 1, 2, 3, ...; b at 10, 11, ... then behind a
        t += 0.01
        assert g.judge(_target(n, stream=7), t_recv=t, t_now=t) is Verdict.ACCEPTED
        assert g.judge(_target(n + 10 - n // 3, stream=9), t_recv=t, t_now=t) \
            is Verdict.DROPPED
    assert (g.stream, g.last_seq, g.accepted, g.dropped, g.other_stream) == (7, 39, 39, 39, 39)
    # the followed stream silent for the deadman time: the other takes over, at any number
    t += CFG.deadman_s + 0.01
    assert g.judge(_target(5, stream=9), t_recv=t, t_now=t) is Verdict.ACCEPTED
    assert (g.stream, g.last_seq) == (9, 5)
    assert g.judge(_target(40, stream=7), t_recv=t, t_now=t + 0.01) is Verdict.DROPPED


def test_a_disarmed_gate_drops_everything_until_armed() -> None:
    g = TargetGate(CFG)
    assert g.judge(_target(5, stream=7), t_recv=1.0, t_now=1.0) is Verdict.ACCEPTED
    g.arm(False)
    for k, t in enumerate(np.arange(1.01, 2.0, 0.01)):
        assert g.judge(_target(6 + k, stream=7), t_recv=t, t_now=t) is Verdict.DROPPED
    g.reset()  # a reset leaves it disarmed
    assert g.judge(_target(1, stream=9), t_recv=2.0, t_now=2.0) is Verdict.DROPPED
    assert (g.accepted, g.disarmed) == (0, 1)
    g.arm(True)  # a pause of the deadman time since the last target: any stream, afresh
    assert not g.waiting(2.0 + CFG.deadman_s)
    assert g.judge(_target(1, stream=11), t_recv=2.0 + CFG.deadman_s,
                   t_now=2.0 + CFG.deadman_s) is Verdict.ACCEPTED
    assert (g.stream, g.last_seq) == (11, 1)


def test_arming_restarts_no_motion_by_itself() -> None:
    """A stream that kept coming through the stop is not followed when armed until it
    pauses for the deadman time; nor is any other that joins it. A reset between (its
    clock back to 0) does not end the wait."""
    g = TargetGate(CFG)
    assert g.judge(_target(1, stream=7), t_recv=1.0, t_now=1.0) is Verdict.ACCEPTED
    g.arm(False)
    t, seq = 1.0, 1
    for _ in range(50):  # disarmed: the sender goes on at 50 Hz
        t, seq = t + 0.02, seq + 1
        assert g.judge(_target(seq, stream=7), t_recv=t, t_now=t) is Verdict.DROPPED
    g.arm(True)
    assert g.waiting(t)
    for k in range(100):  # armed: still sending, never a pause; a second sender joins
        t, seq = t + 0.02, seq + 1
        assert g.judge(_target(seq, stream=7), t_recv=t, t_now=t) is Verdict.DROPPED
        assert g.judge(_target(k + 1, stream=8), t_recv=t, t_now=t) is Verdict.DROPPED
    assert (g.accepted, g.disarmed, g.until_pause) == (1, 50, 200)
    g.clock_restarts(t)  # a reset: the sim's clock starts again at 0
    g.reset()
    t = 0.0
    assert g.waiting(t)
    for _ in range(5):
        t, seq = t + 0.02, seq + 1
        assert g.judge(_target(seq, stream=7), t_recv=t, t_now=t) is Verdict.DROPPED
    t += CFG.deadman_s  # the pause: the hand out of view and back, or a new daemon
    assert not g.waiting(t)
    assert g.judge(_target(seq + 1, stream=7), t_recv=t, t_now=t) is Verdict.ACCEPTED
    t += 0.02
    assert g.judge(_target(seq + 2, stream=7), t_recv=t, t_now=t) is Verdict.ACCEPTED


def test_clamp_zeroes_the_clamped_axes_velocity_only() -> None:
    lo, hi = np.asarray(CFG.workspace_min_m), np.asarray(CFG.workspace_max_m)
    p, v, a = np.array([0.9, 0.0, -0.1]), np.array([0.1, 0.2, -0.3]), np.ones(3)
    clamp_to_box(p, v, lo, hi, a)
    np.testing.assert_array_equal(p, [hi[0], 0.0, lo[2]])
    np.testing.assert_array_equal(v, [0.0, 0.2, 0.0])
    np.testing.assert_array_equal(a, [0.0, 1.0, 0.0])


def _run_shaper(shaper: ReferenceShaper, x_h: np.ndarray, n: int) -> np.ndarray:
    xs = []
    for _ in range(n):
        shaper.track(x_h.copy(), np.zeros(3), np.zeros(3))
        xs.append((shaper.x.copy(), shaper.v.copy(), shaper.a.copy()))
    return np.array(xs)


def test_a_far_jump_is_followed_within_speed_accel_and_jerk_limits() -> None:
    s = ReferenceShaper(CFG, DT)
    s.reset(np.array([0.32, -0.3, 0.45]))
    goal = np.array([0.58, 0.3, 0.05])  # 0.77 m away, in the box
    traj = _run_shaper(s, goal, 3000)
    x, v, a = traj[:, 0], traj[:, 1], traj[:, 2]
    speed = np.linalg.norm(v, axis=1)
    acc = np.linalg.norm(a, axis=1)
    jerk = np.linalg.norm(np.diff(a, axis=0), axis=1) / DT
    assert speed.max() <= CFG.max_speed_mps + 1e-9
    assert acc.max() <= CFG.max_accel_mps2 + 1e-9
    assert jerk.max() <= CFG.max_jerk_mps3 + 1e-6
    assert speed.max() > 0.95 * CFG.max_speed_mps  # it does use the speed it may
    np.testing.assert_allclose(x[-1], goal, atol=1e-4)
    # consistent: x integrates v, v integrates a
    np.testing.assert_allclose(np.diff(x, axis=0), v[1:] * DT, atol=1e-12)
    # no overshoot past the goal along the motion
    along = (x - x[0]) @ (goal - x[0]) / np.linalg.norm(goal - x[0])
    assert along.max() <= np.linalg.norm(goal - x[0]) + 1e-3


def test_behind_an_infeasible_segment_the_reference_does_not_brake() -> None:
    """Teleop targets 67 ms apart that jump 28 mm as the hand starts a retreat (the bundled
    demo): the segment between them needs ±20 m/s², the reference may use 4, so it falls
    behind; the segment's own deceleration in its second half must not slow it down then."""
    seg = HermiteSegment()
    s = ReferenceShaper(CFG, DT)
    p0, v0 = np.array([0.534, 0.151, 0.298]), np.array([-0.035, -0.054, -0.056])
    p1, v1 = np.array([0.513, 0.132, 0.296]), np.array([-0.14, -0.141, -0.043])
    s.reset(p0)
    s.v[:] = v0
    T = 0.067
    seg.set(0.0, T, p0, v0, p1, v1)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    toward = []
    for k in range(int(T / DT) + 1):
        x_h, v_h, a_h = seg.eval(k * DT)
        s.track(x_h.copy(), v_h.copy(), a_h.copy())
        toward.append(float(s.v @ u))
    assert np.linalg.norm(s.x - p1) > 0.01  # still well behind at the segment's end
    assert np.all(np.diff(toward) >= -1e-9)  # and it never slowed down on the way


def test_a_segment_beyond_the_limits_continues_straight_past_its_target() -> None:
    """The same jump: the cubic past T would swing 28 mm back; with the limit it goes on at v1."""
    p0, v0 = np.array([0.534, 0.151, 0.298]), np.array([-0.035, -0.054, -0.056])
    p1, v1 = np.array([0.513, 0.132, 0.296]), np.array([-0.14, -0.141, -0.043])
    T = 0.067
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    free, limited = HermiteSegment(), HermiteSegment(CFG.max_accel_mps2)
    for seg in (free, limited):
        seg.set(0.0, T, p0, v0, p1, v1)
    assert (free.eval(2 * T)[0] - p1) @ u < -0.02  # the unlimited cubic turns back
    np.testing.assert_allclose(limited.eval(2 * T)[0], p1 + v1 * T, atol=1e-12)
    np.testing.assert_allclose(limited.eval(0.5 * T)[0], free.eval(0.5 * T)[0], atol=1e-12)


def test_the_reference_never_leaves_the_workspace() -> None:
    s = ReferenceShaper(CFG, DT)
    s.reset(np.array([0.5, 0.0, 0.3]))
    traj = _run_shaper(s, np.array([5.0, -5.0, -5.0]), 2000)
    lo, hi = np.asarray(CFG.workspace_min_m), np.asarray(CFG.workspace_max_m)
    assert np.all(traj[:, 0] >= lo - 1e-12) and np.all(traj[:, 0] <= hi + 1e-12)
    np.testing.assert_allclose(traj[-1, 0], [hi[0], lo[1], lo[2]], atol=1e-9)


def test_brake_decelerates_at_the_braking_limit_then_holds() -> None:
    s = ReferenceShaper(CFG, DT)
    s.reset(np.array([0.3, 0.0, 0.4]))
    _run_shaper(s, np.array([0.8, 0.0, 0.4]), 150)  # up to speed
    v0 = float(np.linalg.norm(s.v))
    assert v0 > 0.5
    speeds, accs = [], []
    for _ in range(1000):
        s.brake()
        speeds.append(float(np.linalg.norm(s.v)))
        accs.append(float(np.linalg.norm(s.a)))
    a_brake = CFG.brake_accel_fraction * CFG.max_accel_mps2
    assert max(accs) <= a_brake + 1e-9
    assert max(accs) >= a_brake - 1e-9
    speeds = np.array(speeds)
    # at the limit: down to 5 % of the speed in v0/a_brake plus the jerk-limited ramps, ...
    t_slow = (np.nonzero(speeds < 0.05 * v0)[0][0] + 1) * DT
    assert t_slow <= v0 / a_brake + 2 * a_brake / CFG.max_jerk_mps3 + 0.01
    # ... then a soft landing, and a hold
    t_stop = (np.nonzero(speeds == 0.0)[0][0] + 1) * DT
    assert t_stop <= t_slow + 0.15
    assert s.stopped and np.all(speeds[int(t_stop / DT) :] == 0.0)


def test_minimum_jerk_peak_speed_and_rest_to_rest() -> None:
    t = np.linspace(0.0, 1.125, 1126)
    p, v, a = minimum_jerk(t, np.zeros(3), np.array([0.3, 0.0, 0.0]), 1.125)
    assert abs(np.linalg.norm(v, axis=1).max() - 0.5) < 1e-4  # 1.875 · 0.3 / 1.125
    np.testing.assert_allclose(p[[0, -1]], [[0, 0, 0], [0.3, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-9)


def test_hermite_extrapolation_of_30hz_targets_tracks_the_path(figures) -> None:
    """Each 30 Hz target (p, v) closes a cubic from the previous one; evaluated beyond it
    until the next arrives, as the loop does. Holding would cost 16 mm (DESIGN.md)."""
    T, period = 1.125, 1 / 30
    goal = np.array([0.2, 0.2, -0.1])
    t = np.arange(0.0, T + 0.2, DT)
    tk = np.arange(0.0, T + 0.2, period)
    P, _, _ = minimum_jerk(t, np.zeros(3), goal, T)
    Pk, Vk, _ = minimum_jerk(tk, np.zeros(3), goal, T)
    seg = HermiteSegment()
    seg.hold(0.0, Pk[0])
    out, held = [], []
    k = 0
    for ti in t:
        while k + 1 < len(tk) and tk[k + 1] <= ti + 1e-12:
            k += 1
            seg.set(tk[k] - period, period, Pk[k - 1], Vk[k - 1], Pk[k], Vk[k])
        out.append(seg.eval(ti)[0].copy())
        held.append(Pk[k])
    err = np.linalg.norm(P - np.array(out), axis=1)
    err_hold = np.linalg.norm(P - np.array(held), axis=1)
    figures.record("hermite_rms", np.sqrt(np.mean(err**2)) * 1e3, "mm", "<= 0.1")
    figures.record("hold_max", err_hold.max() * 1e3, "mm")
    assert np.sqrt(np.mean(err**2)) <= 1e-4 and err.max() <= 5e-4
    assert err_hold.max() > 0.015


def test_hermite_segment_meets_its_ends_and_continues_linearly() -> None:
    seg = HermiteSegment()
    p0, v0, p1, v1 = np.zeros(3), np.array([0.1, 0, 0]), np.array([0.01, 0.02, 0]), np.zeros(3)
    seg.set(2.0, 0.05, p0, v0, p1, v1)
    np.testing.assert_allclose(seg.eval(2.0)[:2], [p0, v0], atol=1e-12)
    np.testing.assert_allclose(seg.eval(2.05)[:2], [p1, v1], atol=1e-12)
    end = seg.eval(2.1).copy()  # 2T: from here on, constant velocity
    later = seg.eval(2.3)
    np.testing.assert_allclose(later[0], end[0] + end[1] * 0.2, atol=1e-12)
    np.testing.assert_allclose(later[2], 0.0)


def test_orientation_turns_at_most_at_the_angular_speed_and_acceleration_limits() -> None:
    o = OrientationShaper(CFG, DT)
    o.reset(DOWN)
    goal = qt.mul(qt.exp(np.array([0.0, 0.0, 1.5])), DOWN)  # 1.5 rad about z
    o.set_goal(goal)
    angles, w = [], []
    for k in range(5000):
        prev = o.q.copy()
        o.step()
        r = qt.log(qt.mul(o.q, qt.conj(prev)))
        angles.append(float(np.linalg.norm(r)) / DT)
        w.append(o.w.copy())
        if k == 700:  # the goal turns the other way mid-motion
            goal = qt.mul(qt.exp(np.array([0.3, 0.0, -0.5])), DOWN)
            o.set_goal(goal)
    assert max(angles) <= CFG.max_angular_speed_radps * (1 + 1e-6)
    accel = np.linalg.norm(np.diff(np.array(w), axis=0), axis=1) / DT
    assert accel.max() <= CFG.max_angular_accel_radps2 * (1 + 1e-6)
    assert accel.max() > 0.5 * CFG.max_angular_accel_radps2  # the limit was reached
    assert np.linalg.norm(qt.log(qt.mul(goal, qt.conj(o.q)))) < 1e-6
    np.testing.assert_allclose(qt.log(qt.mul(goal, qt.conj(DOWN))), [0.3, 0.0, -0.5], atol=1e-12)


def test_a_sequence_jump_beyond_the_bound_is_rejected_and_the_stream_goes_on() -> None:
    g = TargetGate(CFG)
    assert g.judge(_target(10), t_recv=1.0, t_now=1.0) is Verdict.ACCEPTED
    assert g.judge(_target(2**64 - 1), t_recv=1.01, t_now=1.01) is Verdict.REJECTED
    assert g.judge(_target(11 + CFG.max_seq_jump), t_recv=1.01, t_now=1.01) is Verdict.REJECTED
    assert g.judge(_target(11), t_recv=1.02, t_now=1.02) is Verdict.ACCEPTED  # not locked out
    assert g.judge(_target(11 + CFG.max_seq_jump), t_recv=1.03, t_now=1.03) is Verdict.ACCEPTED
    assert (g.accepted, g.rejected, g.dropped) == (3, 2, 0)


def test_limit_tilt_scales_the_swing_back_and_keeps_the_yaw() -> None:
    """The scalar clamp against the same rule written with the array functions (swing ⊗
    twist about z, the swing scaled to the limit), on random orientations; a few µs each."""
    import time

    from lfd_daemon.robot.safety import limit_tilt

    rng = np.random.default_rng(3)
    z, lim = np.array([0.0, 0.0, 1.0]), np.radians(30.0)
    clamped = 0
    for _ in range(300):
        q = qt.normalize(rng.normal(size=4))
        got, was = limit_tilt(q, DOWN, lim)
        e = qt.mul(q, qt.conj(DOWN))
        twist, swing = qt.swing_twist(e, z)
        assert was == (swing > lim + 1e-9)
        if not was:
            np.testing.assert_array_equal(got, q)
            continue
        clamped += 1
        yaw = qt.exp(float(twist) * z)
        r = qt.log(qt.mul(e, qt.conj(yaw)))
        want = qt.mul(qt.mul(qt.exp(r * (lim / float(swing))), yaw), DOWN)
        assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-9
        t2, s2 = qt.swing_twist(qt.mul(got, qt.conj(DOWN)), z)
        assert abs(float(s2) - lim) < 1e-9 and abs(float(t2) - float(twist)) < 1e-9
    assert clamped > 100
    q = qt.normalize(np.array([0.1, 0.9, 0.3, 0.2]))
    t0 = time.perf_counter()
    for _ in range(2000):
        limit_tilt(q, DOWN, lim)
    assert (time.perf_counter() - t0) / 2000 < 50e-6  # the sim does this for every target
