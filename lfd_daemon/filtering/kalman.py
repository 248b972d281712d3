"""Batched constant-velocity Kalman filter for the 21 hand landmarks.

Each landmark has the state [x, y, z, vx, vy, vz] with F = [[I, dt·I], [0, I]], white
acceleration noise Q = σa²·[[dt⁴/4, dt³/2], [dt³/2, dt²]] per axis, H = [I, 0] and a diagonal
measurement noise R. With diagonal R and a diagonal initial P, P stays block-diagonal per
axis, so the 6×6 filter is exactly three independent 2×2 filters (one per axis). Storing the
three entries of each 2×2 block as (N, 3) arrays makes one step a few dozen elementwise
numpy operations for all landmarks, instead of 21 matrix filters (about 1.4 ms with filterpy).

Coasting (no hand detected) predicts with the hand's recent acceleration, not constant
velocity: a hand lost mid-motion keeps accelerating or braking, and over a 0.15-0.2 s gap the
½·a·t² a constant-velocity prediction ignores is the largest error (some 3-4 cm at 2 m/s²).
The acceleration is each landmark's velocity correction per second, low-passed
(`ACCEL_TAU_S`), averaged over the hand (its landmarks move nearly together, so the mean is
far less noisy than one landmark's), and fades out while coasting (`COAST_ACCEL_TAU_S`).

Gating uses the Mahalanobis distance of each landmark's 3-D innovation (χ², 3 dof); a
landmark gated out for `reinit_frames` frames in a row, or for `reinit_s`, is re-initialised at
its measurement, so a real fast motion cannot lose the track for good.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.config import KalmanConfig

MIN_STD_M = 1e-6  # a zero measurement std would make the innovation covariance singular
ACCEL_TAU_S = 0.03  # low-pass of the acceleration estimate
COAST_ACCEL_TAU_S = 0.2  # the acceleration used while coasting fades with this time constant
MAX_COAST_ACCEL = 4.0  # m/s²: more is noise, not a hand placing things


@dataclass(frozen=True, eq=False)
class KalmanOutput:
    """One filter step. NaN rows for landmarks without a state (never measured, or dropped)."""

    pos: np.ndarray  # (N, 3) m
    vel: np.ndarray  # (N, 3) m/s
    valid: bool  # the filter holds a track
    coasting: bool  # predict-only: the hand was not detected this frame
    accepted: np.ndarray  # (N,) bool: the measurement was used (finite and inside the gate)
    tracked: np.ndarray  # (N,) bool: the landmark has a state


class HandKalman:
    """All landmarks of one hand, filtered together; time is an argument of `step`."""

    def __init__(self, cfg: KalmanConfig, n_points: int = 21) -> None:
        self.cfg = cfg
        self.n = n_points
        self.q = cfg.accel_std**2
        self.reset()

    def reset(self) -> None:
        """Forget the track; the next detection initialises it."""
        shape = (self.n, 3)
        self.p = np.zeros(shape)  # position
        self.v = np.zeros(shape)  # velocity
        self.Ppp = np.zeros(shape)  # per-axis 2×2 covariance blocks [[Ppp, Ppv], [Ppv, Pvv]]
        self.Ppv = np.zeros(shape)
        self.Pvv = np.zeros(shape)
        self.tracked = np.zeros(self.n, bool)
        self.t_update = np.zeros(self.n)  # last accepted measurement per landmark
        self.rejects = np.zeros(self.n, int)  # consecutive gated-out frames
        self.t_first_reject = np.zeros(self.n)
        self.t: float | None = None  # filter time
        self.t_detection = -np.inf  # last frame with a usable detection
        self.acc = np.zeros(shape)  # low-passed acceleration estimate per landmark

    @property
    def valid(self) -> bool:
        return bool(self.tracked.any())

    def covariance(self) -> np.ndarray:
        """(N, 6, 6) covariance in the [x, y, z, vx, vy, vz] ordering."""
        P = np.zeros((self.n, 6, 6))
        ax = np.arange(3)
        P[:, ax, ax] = self.Ppp
        P[:, ax, ax + 3] = self.Ppv
        P[:, ax + 3, ax] = self.Ppv
        P[:, ax + 3, ax + 3] = self.Pvv
        return P

    def step(self, t: float, z: np.ndarray | None, z_std: np.ndarray | None) -> KalmanOutput:
        """Advance to `t` and fuse `z` ((N, 3) m, NaN rows missing; None = hand not detected).

        `z_std` is the per-landmark, per-axis measurement std (N, 3) in metres; None means
        `cfg.meas_std_m` everywhere. A non-increasing `t` is treated as dt = 0 (update only).
        """
        usable = None
        if z is not None:
            z = np.asarray(z, float)
            if z.shape != (self.n, 3) or (z_std is not None and np.shape(z_std) != z.shape):
                raise ValueError(f"z and z_std must have shape ({self.n}, 3)")
            std = (np.full((self.n, 3), self.cfg.meas_std_m) if z_std is None
                   else np.maximum(np.asarray(z_std, float), MIN_STD_M))
            usable = np.isfinite(z).all(axis=1) & np.isfinite(std).all(axis=1)
            if not usable.any():
                usable = None
        if usable is None:
            return self._coast(t)
        if self.valid and t - self.t_detection > self.cfg.max_coast_s:
            self.reset()  # too long without a detection: this is a new track
        self.t_detection = t
        dt = 0.0 if self.t is None else max(t - self.t, 0.0)
        v_pred = self.v.copy()
        self._predict(t)
        r = std**2
        fresh = usable & ~self.tracked
        self._init(fresh, z, r, t)
        old = usable & ~fresh & self.tracked
        y = np.where(old[:, None], z - self.p, 0.0)
        S = self.Ppp + r
        d2 = np.sum(y * y / S, axis=1)
        inside = old & (d2 <= self.cfg.gate_chi2)
        self._update(inside, y, S)
        self._track_accel(inside, v_pred, dt)
        rejected = old & ~inside
        self.t_first_reject[rejected & (self.rejects == 0)] = t
        self.rejects[rejected] += 1
        jump = rejected & ((self.rejects >= self.cfg.reinit_frames)
                           | (t - self.t_first_reject >= self.cfg.reinit_s))
        self._init(jump, z, r, t)
        accepted = fresh | inside | jump
        self.acc[fresh | jump] = 0.0
        self.rejects[accepted] = 0
        self.t_update[accepted] = t
        self._drop_stale(t)
        return self._output(False, accepted)

    def _track_accel(self, m: np.ndarray, v_pred: np.ndarray, dt: float) -> None:
        """Low-pass each updated landmark's velocity change per second (its acceleration)."""
        if dt <= 0.0 or not m.any():
            return
        a = (self.v[m] - v_pred[m]) / dt
        self.acc[m] += (1.0 - np.exp(-dt / ACCEL_TAU_S)) * (a - self.acc[m])

    def _coast(self, t: float) -> KalmanOutput:
        if self.valid and t - self.t_detection <= self.cfg.max_coast_s:
            self._predict(t, self._coast_accel(t))
            self._drop_stale(t)
            return self._output(True, np.zeros(self.n, bool))
        if self.valid:
            self.reset()
        return self._output(False, np.zeros(self.n, bool))

    def _coast_accel(self, t: float) -> np.ndarray:
        """The hand's acceleration for the coasting step ending at `t`, faded since the last
        detection, bounded."""
        a = self.acc[self.tracked].mean(axis=0)
        norm = float(np.linalg.norm(a))
        if norm > MAX_COAST_ACCEL:
            a = a * (MAX_COAST_ACCEL / norm)
        t0 = self.t if self.t is not None else t
        mid = 0.5 * (t0 + t) - self.t_detection
        return a * np.exp(-max(mid, 0.0) / COAST_ACCEL_TAU_S)

    def _predict(self, t: float, acc: np.ndarray | None = None) -> None:
        """Constant-velocity prediction to `t`; with `acc` (3,), also that acceleration."""
        dt = 0.0 if self.t is None else max(t - self.t, 0.0)
        self.t = t if self.t is None else max(self.t, t)
        if dt == 0.0:
            return
        q = self.q
        self.p += dt * self.v
        if acc is not None:
            self.p += 0.5 * dt * dt * acc
            self.v += dt * acc
        self.Ppp += 2.0 * dt * self.Ppv + dt * dt * self.Pvv + q * dt**4 / 4.0
        self.Ppv += dt * self.Pvv + q * dt**3 / 2.0
        self.Pvv += q * dt * dt

    def _update(self, m: np.ndarray, y: np.ndarray, S: np.ndarray) -> None:
        """Fuse the landmarks `m`; a zero gain leaves the others exactly unchanged."""
        mm = m[:, None]
        Kp = np.where(mm, self.Ppp / S, 0.0)
        Kv = np.where(mm, self.Ppv / S, 0.0)
        y = np.where(mm, y, 0.0)
        self.p += Kp * y
        self.v += Kv * y
        # P ← (I − KH) P, written out for the 2×2 block
        self.Pvv -= Kv * self.Ppv
        self.Ppv *= 1.0 - Kp
        self.Ppp *= 1.0 - Kp

    def _init(self, m: np.ndarray, z: np.ndarray, r: np.ndarray, t: float) -> None:
        """Start landmarks `m` at their measurement, at rest with a large velocity variance."""
        if not m.any():
            return
        self.p[m] = z[m]
        self.v[m] = 0.0
        self.Ppp[m] = r[m]
        self.Ppv[m] = 0.0
        self.Pvv[m] = self.cfg.init_vel_std_mps**2
        self.tracked |= m
        self.t_update[m] = t

    def _drop_stale(self, t: float) -> None:
        """A landmark unmeasured for longer than the coasting limit has no usable state."""
        stale = self.tracked & (t - self.t_update > self.cfg.max_coast_s)
        self.tracked &= ~stale

    def _output(self, coasting: bool, accepted: np.ndarray) -> KalmanOutput:
        m = self.tracked[:, None]
        return KalmanOutput(np.where(m, self.p, np.nan), np.where(m, self.v, np.nan),
                            self.valid, coasting and self.valid, accepted, self.tracked.copy())
