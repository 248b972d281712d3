"""RTS smoothing of a segment window with filterpy (constant velocity in 3-D, variable dt)."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

INIT_VEL_STD_MPS = 1.0  # the window starts with an unknown velocity


def cv_matrices(dt: np.ndarray, accel_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-step F and white-acceleration Q (n, 6, 6) for the state [x y z vx vy vz]."""
    n = len(dt)
    eye = np.eye(3)
    F = np.tile(np.eye(6), (n, 1, 1))
    F[:, :3, 3:] = dt[:, None, None] * eye
    q = accel_std**2 * np.stack([
        np.stack([dt**4 / 4, dt**3 / 2], axis=-1), np.stack([dt**3 / 2, dt**2], axis=-1)
    ], axis=-2)  # (n, 2, 2)
    Q = np.einsum("nij,kl->nikjl", q, eye).reshape(n, 6, 6)
    return F, Q


def rts_smooth(
    t_s: np.ndarray, pos: np.ndarray, measured: np.ndarray, accel_std: float, meas_std_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed positions and velocities (n, 3) at the times `t_s`.

    `measured` marks samples that are observations; the others (coasting predictions) are
    filled in by the smoother. Non-increasing times are treated as dt = 0.
    """
    t_s = np.asarray(t_s, float)
    pos = np.asarray(pos, float)
    measured = np.asarray(measured, bool)
    if not measured.any():
        measured = np.ones(len(t_s), bool)
    dt = np.maximum(np.diff(t_s, prepend=t_s[0]), 0.0)
    Fs, Qs = cv_matrices(dt, accel_std)
    kf = KalmanFilter(dim_x=6, dim_z=3)
    first = int(np.argmax(measured))
    kf.x = np.concatenate([pos[first], np.zeros(3)])
    kf.P = np.diag(np.r_[np.full(3, (10 * meas_std_m) ** 2), np.full(3, INIT_VEL_STD_MPS**2)])
    kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
    kf.R = meas_std_m**2 * np.eye(3)
    zs = [p if m else None for p, m in zip(pos, measured, strict=True)]
    xs, Ps, _, _ = kf.batch_filter(zs, Fs=Fs, Qs=Qs)
    xs, _, _, _ = kf.rts_smoother(xs, Ps, Fs=Fs, Qs=Qs)
    return xs[:, :3].copy(), xs[:, 3:].copy()
