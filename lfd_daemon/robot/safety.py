"""Target safety for the 1 kHz loop: validation, staleness, workspace clamp, motion limits.

Pure (numpy + messages); every time is an argument on the sim clock.

- `check_target` rejects what must never move the robot: non-finite numbers, wrong shapes,
  unknown kinds, a quaternion far from unit norm, a velocity above `max_target_speed_mps`,
  a position more than `workspace_reject_m` outside the workspace box.
- `TargetGate` follows one stream (the senders' ids) at a time: another stream's targets are
  dropped while it lives, so two daemons never take turns moving the arm. It drops what is
  merely late: received longer than `max_target_age_s` ago, or a sequence number not newer
  than the last accepted one; it rejects a live stream's sequence number that jumps ahead by
  more than `max_seq_jump` (one forged 2^64−1 would otherwise lock the stream out). Once the
  stream has been silent for the deadman time, any stream may take over and number afresh
  (a new daemon starts at 1). Disarmed (an operator's stop), it drops every target until
  armed again; a reset leaves that as it is.
- `ReferenceShaper` moves the Cartesian reference towards the interpolated one within the
  speed, acceleration and jerk limits (below Franka's 1.7 m/s, 13 m/s², 6500 m/s³), brakes
  before each face of the workspace box so that neither it nor the arm's TCP crosses it (a
  clamped axis gets no feed-forward velocity) and, for the deadman or a hold, decelerates at
  the braking limit and then holds. The braking limit is a fraction of the acceleration
  limit: the arm lags its reference at the onset (torque-rate limit) and then brakes up to
  ~9 % harder to catch up, and must itself stay within the limit.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.config import RobotConfig
from lfd_daemon.messages import Target, TargetKind

KINDS = (TargetKind.POSE, TargetKind.HOLD, TargetKind.GRIPPER)


class Verdict(Enum):
    ACCEPTED = "accepted"
    REJECTED = "rejected"
    DROPPED = "dropped"


def _vec(x: object, n: int) -> np.ndarray | None:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        return None
    return a


def check_target(target: Target, cfg: RobotConfig) -> str | None:
    """The reason a target must be rejected, or None when it is usable."""
    if target.kind not in KINDS:
        return f"unknown kind {target.kind!r}"
    if not isinstance(target.seq, int | np.integer) or target.seq < 0:
        return "bad sequence number"
    if not math.isfinite(target.t_sent):
        return "non-finite t_sent"
    w = target.gripper_width
    if not isinstance(w, float | int | np.floating) or math.isinf(w):
        return "bad gripper width"
    if not math.isnan(w) and not -0.01 <= w <= cfg.gripper_max_width_m + 0.01:
        return f"gripper width {w} m out of range"
    if target.kind == TargetKind.GRIPPER:
        return None
    p, q, v = _vec(target.position, 3), _vec(target.quat_wxyz, 4), _vec(target.velocity, 3)
    if p is None or q is None or v is None:
        return "position, quaternion or velocity not finite or of the wrong size"
    if target.kind == TargetKind.HOLD:
        return None
    lo = np.asarray(cfg.workspace_min_m) - cfg.workspace_reject_m
    hi = np.asarray(cfg.workspace_max_m) + cfg.workspace_reject_m
    if np.any(p < lo) or np.any(p > hi):
        return f"position {p.round(3).tolist()} m far outside the workspace"
    if abs(float(np.linalg.norm(q)) - 1.0) > 0.1:
        return "quaternion not of unit norm"
    if float(np.linalg.norm(v)) > cfg.max_target_speed_mps:
        return f"target speed {float(np.linalg.norm(v)):.3g} m/s too high"
    return None


class TargetGate:
    """Sequence-number and receive-time staleness; counts what it accepts, rejects, drops."""

    def __init__(self, cfg: RobotConfig) -> None:
        self.cfg = cfg
        self.armed = True
        # receipt of the newest target dropped while disarmed, or armed again before a pause
        self.t_held = -math.inf
        self.reset()

    def reset(self) -> None:
        self.last_seq = 0
        self.stream = 0  # of the last accepted target
        self.t_last = -math.inf  # receive time of the last accepted target
        self.accepted = 0
        self.rejected = 0
        self.dropped = 0
        self.other_stream = 0  # of `dropped`: another stream's while this one lived
        self.disarmed = 0  # of `dropped`: while disarmed
        self.until_pause = 0  # of `dropped`: armed again, before the targets paused

    def judge(self, target: Target, t_recv: float, t_now: float) -> Verdict:
        if check_target(target, self.cfg) is not None or not math.isfinite(t_recv):
            self.rejected += 1
            return Verdict.REJECTED
        if not self.armed or self.waiting(t_recv):
            self.dropped += 1
            if self.armed:
                self.until_pause += 1
            else:
                self.disarmed += 1
            self.t_held = max(self.t_held, t_recv)
            return Verdict.DROPPED
        stream_alive = t_now - self.t_last < self.cfg.deadman_s
        if stream_alive and target.stream != self.stream:
            self.dropped += 1
            self.other_stream += 1
            return Verdict.DROPPED
        if stream_alive and target.seq - self.last_seq > self.cfg.max_seq_jump:
            # adopted, it would make every later target of the stream look old
            self.rejected += 1
            return Verdict.REJECTED
        late = t_recv < t_now - self.cfg.max_target_age_s
        if late or (stream_alive and target.seq <= self.last_seq):
            self.dropped += 1
            return Verdict.DROPPED
        self.last_seq = int(target.seq)
        self.stream = int(target.stream)
        self.t_last = min(t_recv, t_now)
        self.accepted += 1
        return Verdict.ACCEPTED

    def clock_restarts(self, t_was: float) -> None:
        """The sim's clock goes back to 0 (a reset) from `t_was`: a wait for a pause goes on."""
        self.t_held -= t_was

    def waiting(self, t_now: float) -> bool:
        """Armed again, but the targets that came through the stop have not yet paused."""
        return self.armed and t_now - self.t_held < self.cfg.deadman_s

    def arm(self, armed: bool) -> None:
        """Disarmed, every target is dropped. Armed again, a release must not restart the
        motion by itself (ISO 13850, IEC 60204-1): targets from a sender that kept sending
        through the stop stay dropped until they pause for the deadman time (that daemon
        stopped, or a teleop hand out of view and back). Then the next target of any stream
        is taken, numbered afresh."""
        self.armed = armed
        self.t_last = -math.inf


def clip(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float, out: np.ndarray
         ) -> None:
    """`np.clip(x, lo, hi, out=out)` as its two ufuncs: np.clip's Python wrapper cost ~4 µs
    a call, and the 1 kHz step makes several."""
    np.minimum(np.maximum(x, lo, out=out), hi, out=out)


def clamp_to_box(
    p: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray, a: np.ndarray | None = None
) -> None:
    """Clamp p into [lo, hi] in place; on a clamped axis zero v (and a)."""
    out = (p < lo) | (p > hi)
    if out.any():
        clip(p, lo, hi, p)
        v[out] = 0.0
        if a is not None:
            a[out] = 0.0


def _clip_norm(x: np.ndarray, limit: float) -> None:
    n2 = float(x @ x)
    if n2 > limit * limit:
        x *= limit / math.sqrt(n2)


class ReferenceShaper:
    """The Cartesian reference (x, v, a) that the controller tracks, limited and in the box.

    Tracking: v_des = v_h + ω·(x_h − x − v·dt), its correction capped so the reference can still
    brake at half the acceleration limit; a = a_h + k_v·(v_des − v), without a_h while that
    cap holds (the reference is behind a path it cannot follow: a Hermite segment between
    targets that jump needs ±20 m/s², and its second half's deceleration would drive the
    reference backwards, away from the target). Then |a| ≤ a_max,
    |Δa| ≤ j_max·dt, |v| ≤ v_max. When the reference starts on the interpolated path and the
    path is within limits, x follows it exactly.
    """

    OMEGA = 30.0  # 1/s, position correction bandwidth
    K_V = 60.0  # 1/s, velocity tracking gain
    STOPPED_MPS = 1e-4

    def __init__(self, cfg: RobotConfig, dt: float, x_arm: np.ndarray | None = None) -> None:
        self.dt = dt
        self.v_max = cfg.max_speed_mps
        self.a_max = cfg.max_accel_mps2
        self.a_brake = cfg.brake_accel_fraction * cfg.max_accel_mps2
        self.da_max = cfg.max_jerk_mps3 * dt
        self.a_face = self.a_brake
        # one step, plus full acceleration to full braking at the jerk limit
        self.lead_s = dt + (self.a_max + self.a_brake) / cfg.max_jerk_mps3
        self.lo = np.asarray(cfg.workspace_min_m, dtype=float)
        self.hi = np.asarray(cfg.workspace_max_m, dtype=float)
        self.x = np.zeros(3)
        self.v = np.zeros(3)
        self.a = np.zeros(3)
        self.x_arm = self.x if x_arm is None else x_arm  # the tracking arm's TCP, read each step
        self._dx = np.zeros(3)
        self._cmd = np.zeros(3)
        self.stopped = True

    def reset(self, x: np.ndarray) -> None:
        self.x[:] = x
        clamp_to_box(self.x, self.v, self.lo, self.hi)
        self.v[:] = 0.0
        self.a[:] = 0.0
        self.stopped = True

    def track(self, x_h: np.ndarray, v_h: np.ndarray, a_h: np.ndarray) -> None:
        """One step towards the interpolated (x_h, v_h, a_h); they are clamped in place."""
        clamp_to_box(x_h, v_h, self.lo, self.hi, a_h)
        dx = self._dx  # ω·(x_h − where the reference lands this step at its present speed)
        np.multiply(self.v, -self.dt, out=dx)
        dx += x_h
        dx -= self.x
        dx *= self.OMEGA
        n = math.sqrt(float(dx @ dx))
        cap = math.sqrt(self.a_max * n / self.OMEGA)  # √(2·(a_max/2)·|x_h − x|)
        behind = n > cap
        if behind:
            dx *= cap / n
        dx += v_h
        _clip_norm(dx, self.v_max)
        cmd = self._cmd
        np.subtract(dx, self.v, out=cmd)
        cmd *= self.K_V
        if not behind:  # off the path, the path's acceleration would push the wrong way
            cmd += a_h
        self._integrate(cmd)
        self.stopped = False

    def brake(self) -> None:
        """One step of decelerating at the braking limit; then hold still."""
        if self.stopped:
            return
        cmd = self._cmd
        np.multiply(self.v, -self.K_V, out=cmd)
        self._integrate(cmd, self.a_brake)
        if float(self.v @ self.v) < self.STOPPED_MPS**2 and float(self.a @ self.a) < 1e-2:
            self.v[:] = 0.0
            self.a[:] = 0.0
            self.stopped = True

    def _integrate(self, a_cmd: np.ndarray, a_lim: float | None = None) -> None:
        _clip_norm(a_cmd, self.a_max if a_lim is None else a_lim)
        self._brake_before_faces(a_cmd)
        a_cmd -= self.a
        _clip_norm(a_cmd, self.da_max)
        self.a += a_cmd
        v_prev = self.v.copy()
        self.v += self.a * self.dt
        n2 = float(self.v @ self.v)
        if n2 > self.v_max**2:
            self.v *= self.v_max / math.sqrt(n2)
            self.a[:] = (self.v - v_prev) / self.dt
        self.x += self.v * self.dt
        clamp_to_box(self.x, self.v, self.lo, self.hi, self.a)

    def _brake_before_faces(self, a_cmd: np.ndarray) -> None:
        """Cap a_cmd per axis so that the velocity after this step can still stop at each face
        of the box braking at a_face: v ≤ √(2·a_face·(d − |v|·lead)), d the distance to the
        face ahead, lead the time the jerk limit needs to turn full acceleration into full
        braking. A reference stopped at a face only by the clamp leaves the arm (which lags
        it) to overshoot by its momentum: 7-15 mm at 0.25-0.5 m/s (issue 12)."""
        v, x, dt = self.v, self.x, self.dt
        arm = self.x_arm
        room_hi = self.hi - np.maximum(x, arm) - self.lead_s * np.maximum(v, 0.0)
        room_lo = np.minimum(x, arm) - self.lo - self.lead_s * np.maximum(-v, 0.0)
        v_hi = np.sqrt(2.0 * self.a_face * np.maximum(room_hi, 0.0))
        v_lo = np.sqrt(2.0 * self.a_face * np.maximum(room_lo, 0.0))
        a_hi = (v_hi - v) / dt
        a_lo = (-v_lo - v) / dt
        capped = (a_cmd > a_hi) | (a_cmd < a_lo)
        if not capped.any():
            return
        clip(a_cmd, a_lo, a_hi, a_cmd)
        # braking comes first; the other axes share what is left of the acceleration limit
        n2 = float(a_cmd[capped] @ a_cmd[capped])
        if n2 >= self.a_max**2:
            a_cmd[capped] *= self.a_max / math.sqrt(n2)
            a_cmd[~capped] = 0.0
        else:
            free = a_cmd[~capped]
            _clip_norm(free, math.sqrt(self.a_max**2 - n2))
            a_cmd[~capped] = free


def limit_tilt(q_wxyz: np.ndarray, q_down_wxyz: np.ndarray, max_tilt_rad: float
               ) -> tuple[np.ndarray, bool]:
    """`q` with its approach axis at most `max_tilt_rad` from the gripper-down one: e = q ⊗
    q_down⁻¹ split as swing ⊗ twist about the base z, the swing scaled back to the limit, the
    twist (yaw) kept; True when it was clamped. The sim calls it for every target (a flood is
    thousands a second), so it works on scalars: a few microseconds, no array."""
    w, x, y, z = qt.normalized1(qt.mul1(q_wxyz, qt.conj1(q_down_wxyz)))
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    if 1.0 - 2.0 * (x * x + y * y) >= math.cos(max_tilt_rad):  # cos of the swing angle
        return q_wxyz, False
    n = math.hypot(w, z)
    twist = (w / n, 0.0, 0.0, z / n) if n > 1e-12 else (1.0, 0.0, 0.0, 0.0)
    r = qt.log1(qt.mul1((w, x, y, z), qt.conj1(twist)))  # the swing, about a horizontal axis
    k = max_tilt_rad / math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    swing = qt.exp1((r[0] * k, r[1] * k, r[2] * k))
    return np.array(qt.mul1(qt.mul1(swing, twist), q_down_wxyz)), True


class OrientationShaper:
    """The orientation reference: turns towards the target at ≤ ω_max, its angular velocity
    changing at ≤ α_max, slowing within τ (and in time to stop at α_max)."""

    TAU_S = 0.1

    def __init__(self, cfg: RobotConfig, dt: float) -> None:
        self.dt = dt
        self.w_max = cfg.max_angular_speed_radps
        self.dw_max = cfg.max_angular_accel_radps2 * dt
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.q_goal = self.q.copy()
        self.w = np.zeros(3)
        self.at_goal = True

    def reset(self, q: np.ndarray) -> None:
        self.q[:] = q / np.linalg.norm(q)
        self.q_goal[:] = self.q
        self.w[:] = 0.0
        self.at_goal = True

    def set_goal(self, q: np.ndarray) -> None:
        q = q / np.linalg.norm(q)
        if not np.array_equal(q, self.q_goal):
            self.q_goal[:] = q
            self.at_goal = False

    def step(self) -> None:
        if self.at_goal:
            return
        r = np.array(qt.log1(qt.mul1(self.q_goal, qt.conj1(self.q))))  # shortest way to goal
        angle = math.sqrt(float(r @ r))
        if angle < 1e-9:
            self.q[:] = self.q_goal
            self.w[:] = 0.0
            self.at_goal = True
            return
        speed = min(self.w_max, angle / self.TAU_S,
                    math.sqrt(2.0 * self.dw_max / self.dt * angle))
        dw = r * (speed / angle) - self.w
        n = math.sqrt(float(dw @ dw))
        self.w += dw if n <= self.dw_max else dw * (self.dw_max / n)
        self.q[:] = qt.normalized1(qt.mul1(qt.exp1(self.w * self.dt), self.q))
