"""Error-state (multiplicative) Kalman filter of the hand's orientation on SO(3) (pure).

Nominal state: the orientation q̂ (unit quaternion wxyz, hand frame → C) and the angular
velocity ω̂ (rad/s, in C). The error state δx = (δθ, δω) lives in the tangent space, with
q = exp(δθ) ⊗ q̂ (errors on the left, in C's axes), so its covariance P (6×6) never meets the
quaternion's unit constraint (Markley 2003; Solà 2017, "Quaternion kinematics for the
error-state Kalman filter"). Constant angular velocity with white angular acceleration:

    q̂' = exp(ω̂ dt) ⊗ q̂,   F ≈ [[I, dt·I], [0, I]],
    Q = σα² [[dt⁴/4·I, dt³/2·I], [dt³/2·I, dt²·I]]   (as the position filter's).

A measured orientation z gives the innovation r = log(z ⊗ q̂⁻¹) (the shortest rotation, so q
and −q are one measurement), H = [I, 0], R = diag(σ_tilt², σ_tilt², σ_roll²) in C: a hand
frame's turn about the viewing axis comes from the pixels, its tilt from depth readings a
few millimetres apart, several times noisier. Gating by the χ²(3) Mahalanobis distance of r;
a frame 180° off (a flipped palm) is far outside the gate. A track gated out for
`reinit_frames` frames or `reinit_s` restarts at the measurement, as positions do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.config import OrientationConfig
from lfd_daemon.perception.orientation import HandednessLatch, hand_frames

_NAN4 = np.full(4, np.nan)
_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True, eq=False)
class RotationOutput:
    """One filter step; NaN while there is no track."""

    quat_wxyz: np.ndarray  # (4,) hand frame → C
    angvel_radps: np.ndarray  # (3,) in C
    valid: bool  # the filter holds a track
    coasting: bool  # predict-only: no usable measurement this frame
    accepted: bool  # the measurement was used (inside the gate, or a restart)


class RotationFilter:
    """Orientation and angular velocity; time is an argument of `step`.

    With F's rotation block taken as I (the covariance is not turned with the frame, an
    O(ω·dt) effect on P only; the state itself is propagated exactly), diagonal R and
    isotropic Q, P stays block-diagonal per axis of C: three 2×2 filters, stepped here in
    plain floats (a few microseconds instead of the ~0.8 ms of 6×6 numpy products)."""

    def __init__(self, cfg: OrientationConfig) -> None:
        self.cfg = cfg
        self.r = (cfg.tilt_std_rad**2, cfg.tilt_std_rad**2, cfg.roll_std_rad**2)
        self.reset()

    def reset(self) -> None:
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.w = [0.0, 0.0, 0.0]
        self.Ptt = [0.0, 0.0, 0.0]  # per-axis 2×2 blocks [[Ptt, Ptw], [Ptw, Pww]]
        self.Ptw = [0.0, 0.0, 0.0]
        self.Pww = [0.0, 0.0, 0.0]
        self.valid = False
        self.t: float | None = None
        self.t_update = -math.inf
        self.rejects = 0
        self.t_first_reject = 0.0

    def covariance(self) -> np.ndarray:
        """(6, 6) error-state covariance in the (δθ, δω) ordering."""
        P = np.zeros((6, 6))
        ax = np.arange(3)
        P[ax, ax], P[ax + 3, ax + 3] = self.Ptt, self.Pww
        P[ax, ax + 3] = P[ax + 3, ax] = self.Ptw
        return P

    def step(self, t: float, z_wxyz: np.ndarray | None) -> RotationOutput:
        """Advance to `t` and fuse the measured orientation (None or NaN: none this frame).
        A non-increasing `t` is treated as dt = 0 (update only)."""
        if self.valid and t - self.t_update > self.cfg.max_coast_s:
            self.reset()
        z = None if z_wxyz is None else [float(v) for v in z_wxyz]
        if z is None or not all(map(math.isfinite, z)):
            if self.valid:
                self._predict(t)
            return self._output(True, False)
        n = math.sqrt(sum(v * v for v in z))
        z = [v / n for v in z]
        if not self.valid:
            self._init(t, z)
            return self._output(False, True)
        self._predict(t)
        r = qt.log1(qt.mul1(z, qt.conj1(self.q)))
        S = [self.Ptt[i] + self.r[i] for i in range(3)]
        if sum(r[i] * r[i] / S[i] for i in range(3)) <= self.cfg.gate_chi2:
            dth = [0.0, 0.0, 0.0]
            for i in range(3):
                kt, kw = self.Ptt[i] / S[i], self.Ptw[i] / S[i]
                dth[i] = kt * r[i]
                self.w[i] += kw * r[i]
                # P ← (I − KH) P, written out for the 2×2 block
                self.Pww[i] -= kw * self.Ptw[i]
                self.Ptw[i] *= 1.0 - kt
                self.Ptt[i] *= 1.0 - kt
            self.q = qt.normalized1(qt.mul1(qt.exp1(dth), self.q))
            self.rejects = 0
            self.t_update = t
            return self._output(False, True)
        if self.rejects == 0:
            self.t_first_reject = t
        self.rejects += 1
        if (self.rejects >= self.cfg.reinit_frames
                or t - self.t_first_reject >= self.cfg.reinit_s):
            self._init(t, z)
            return self._output(False, True)
        return self._output(False, False)

    def _init(self, t: float, z: list[float]) -> None:
        """Start at the measurement, at rest, with a large angular-velocity variance; the sign
        nearest the last output, so a restart does not flip the quaternion's sign."""
        if sum(a * b for a, b in zip(z, self.q, strict=True)) < 0.0:
            z = [-v for v in z]
        self.q = tuple(z)
        self.w = [0.0, 0.0, 0.0]
        self.Ptt = list(self.r)
        self.Ptw = [0.0, 0.0, 0.0]
        self.Pww = [self.cfg.init_angvel_std**2] * 3
        self.valid = True
        self.t = t if self.t is None else max(t, self.t)
        self.t_update = t
        self.rejects = 0

    def _predict(self, t: float) -> None:
        dt = 0.0 if self.t is None else max(t - self.t, 0.0)
        self.t = t if self.t is None else max(self.t, t)
        if dt == 0.0:
            return
        self.q = qt.normalized1(qt.mul1(qt.exp1([v * dt for v in self.w]), self.q))
        q = self.cfg.ang_accel_std**2
        for i in range(3):
            self.Ptt[i] += 2.0 * dt * self.Ptw[i] + dt * dt * self.Pww[i] + q * dt**4 / 4.0
            self.Ptw[i] += dt * self.Pww[i] + q * dt**3 / 2.0
            self.Pww[i] += q * dt * dt

    def _output(self, coasting: bool, accepted: bool) -> RotationOutput:
        if not self.valid:
            return RotationOutput(_NAN4, _NAN3, False, False, False)
        return RotationOutput(np.array(self.q), np.array(self.w), True, coasting, accepted)


class HandOrientation:
    """The orientation stage, one call per colour frame: the hand frame of the landmarks,
    with the track's handedness latched, filtered."""

    def __init__(self, cfg: OrientationConfig) -> None:
        self.filter = RotationFilter(cfg)
        self.latch = HandednessLatch()
        self.measured: np.ndarray = _NAN4  # the last frame's unfiltered hand frame

    def step(self, t: float, xyz: np.ndarray | None, handedness: int) -> RotationOutput:
        """`xyz` (21, 3) m in C, NaN where missing (None: no hand); `handedness` MediaPipe's
        label (0, 1; -1 unknown)."""
        if not self.filter.valid:
            self.latch.reset()
        z = None
        if xyz is not None:
            right = self.latch.update(handedness)
            z = hand_frames(np.asarray(xyz, float)[None], right)[0]
        self.measured = _NAN4 if z is None else z
        out = self.filter.step(t, z)
        if not out.valid:
            self.latch.reset()
        return out
