"""RTS smoothing of a segment window (constant velocity in 3-D, variable dt).

The model is the same on each axis and every measurement sees all three (H = [I 0], R
isotropic), so the 6-D filter is three 2-D filters sharing one covariance: the covariance
recursion and both gains run once on scalars, then each axis's means on Python floats.
Equal to filterpy's `batch_filter` + `rts_smoother` on the 6-D model (Joseph-form update;
checked in `tests/unit/segmentation/test_smooth.py`), and 0.4 ms for 150 samples against
filterpy's 5.6 ms: a window is smoothed at each grasp and release.
"""

from __future__ import annotations

import numpy as np

INIT_VEL_STD_MPS = 1.0  # the window starts with an unknown velocity


def _predicted(p00: float, p01: float, p11: float, d: float, a2: float
               ) -> tuple[float, float, float]:
    """F P Fᵀ + Q of one axis: F = [[1, d], [0, 1]], Q = a² [[d⁴/4, d³/2], [d³/2, d²]]."""
    return (p00 + 2 * d * p01 + d * d * p11 + a2 * d**4 / 4,
            p01 + d * p11 + a2 * d**3 / 2, p11 + a2 * d * d)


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
    n = len(t_s)
    dts = np.maximum(np.diff(t_s, prepend=t_s[0]), 0.0).tolist()
    seen, z = measured.tolist(), pos.tolist()
    a2, r = accel_std**2, meas_std_m**2
    # the covariance, the Kalman gains and the RTS gains: once, shared by the three axes
    k0s, k1s = [0.0] * n, [0.0] * n
    cov = [(0.0, 0.0, 0.0)] * n  # filtered P00, P01, P11 (the means' smoothing needs no other)
    p00, p01, p11 = (10 * meas_std_m) ** 2, 0.0, INIT_VEL_STD_MPS**2
    for i in range(n):
        p00, p01, p11 = _predicted(p00, p01, p11, dts[i], a2)
        if seen[i]:  # update with H = [1, 0], Joseph form as filterpy
            s = p00 + r
            k0, k1 = k0s[i], k1s[i] = p00 / s, p01 / s
            m = 1.0 - k0  # (I - KH) = [[m, 0], [-k1, 1]]
            p00, p01, p11 = (m * m * p00 + r * k0 * k0,
                             m * (p01 - k1 * p00) + r * k0 * k1,
                             k1 * k1 * p00 - 2 * k1 * p01 + p11 + r * k1 * k1)
        cov[i] = (p00, p01, p11)
    gains = [(0.0, 0.0, 0.0, 0.0)] * n
    for k in range(n - 1):  # RTS gain G = P_k Fᵀ (F P_k Fᵀ + Q)⁻¹, next step's F, Q
        d = dts[k + 1]
        c00, c01, c11 = cov[k]
        q00, q01, q11 = _predicted(c00, c01, c11, d, a2)
        det = q00 * q11 - q01 * q01
        i00, i01, i11 = q11 / det, -q01 / det, q00 / det
        b00, b01 = c00 + d * c01, c01  # P_k Fᵀ = [[c00 + d c01, c01], [c01 + d c11, c11]]
        b10, b11 = c01 + d * c11, c11
        gains[k] = (b00 * i00 + b01 * i01, b00 * i01 + b01 * i11,
                    b10 * i00 + b11 * i01, b10 * i01 + b11 * i11)
    # the means, an axis at a time on Python floats: numpy's per-call cost on (3,) arrays
    # was most of the time (2.0 ms for 150 samples, against filterpy's 5.6 ms)
    first = seen.index(True)
    xp, xv = np.empty((n, 3)), np.empty((n, 3))
    for a in range(3):
        ps, vs = [0.0] * n, [0.0] * n
        p, v = z[first][a], 0.0
        for i in range(n):
            p = p + dts[i] * v
            if seen[i]:
                innov = z[i][a] - p
                p, v = p + k0s[i] * innov, v + k1s[i] * innov
            ps[i], vs[i] = p, v
        for k in range(n - 2, -1, -1):
            d = dts[k + 1]
            g00, g01, g10, g11 = gains[k]
            e_p, e_v = ps[k + 1] - (ps[k] + d * vs[k]), vs[k + 1] - vs[k]
            ps[k] += g00 * e_p + g01 * e_v
            vs[k] += g10 * e_p + g11 * e_v
        xp[:, a], xv[:, a] = ps, vs
    return xp, xv
