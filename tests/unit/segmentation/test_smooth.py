"""The segment smoother against filterpy's 6-D filter and RTS smoother on the same model."""

from __future__ import annotations

import time

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from lfd_daemon.segmentation.smooth import INIT_VEL_STD_MPS, rts_smooth


def _filterpy(t_s, pos, measured, accel_std, meas_std_m):
    """The reference: filterpy's KalmanFilter in 6-D, Fs/Qs per step."""
    dt = np.maximum(np.diff(t_s, prepend=t_s[0]), 0.0)
    eye = np.eye(3)
    Fs = np.tile(np.eye(6), (len(dt), 1, 1))
    Fs[:, :3, 3:] = dt[:, None, None] * eye
    q = accel_std**2 * np.stack([np.stack([dt**4 / 4, dt**3 / 2], -1),
                                 np.stack([dt**3 / 2, dt**2], -1)], -2)
    Qs = np.einsum("nij,kl->nikjl", q, eye).reshape(len(dt), 6, 6)
    kf = KalmanFilter(dim_x=6, dim_z=3)
    first = int(np.argmax(measured))
    kf.x = np.concatenate([pos[first], np.zeros(3)])
    kf.P = np.diag(np.r_[np.full(3, (10 * meas_std_m) ** 2), np.full(3, INIT_VEL_STD_MPS**2)])
    kf.H = np.hstack([eye, np.zeros((3, 3))])
    kf.R = meas_std_m**2 * eye
    xs, Ps, _, _ = kf.batch_filter([p if m else None for p, m in zip(pos, measured, strict=True)],
                                   Fs=Fs, Qs=Qs)
    xs, _, _, _ = kf.rts_smoother(xs, Ps, Fs=Fs, Qs=Qs)
    return xs[:, :3], xs[:, 3:]


@pytest.mark.parametrize("seed", range(6))
def test_equal_to_filterpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 200))
    t = np.cumsum(rng.uniform(0.005, 0.1, n))
    t[rng.integers(0, n, 3)] -= 0.05  # non-increasing stamps: dt = 0
    pos = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    measured = rng.random(n) > 0.2
    accel, meas = float(rng.uniform(0.5, 5)), float(rng.uniform(0.001, 0.02))
    p, v = rts_smooth(t, pos, measured, accel, meas)
    p_ref, v_ref = _filterpy(t, pos, measured if measured.any() else ~measured, accel, meas)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-7)


def test_faster_than_filterpy(figures) -> None:
    rng = np.random.default_rng(9)
    n = 150  # 10 s at 15 fps: a long move
    t = np.arange(n) / 15.0
    pos = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    measured = np.ones(n, bool)

    def best_ms(fn) -> float:
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn(t, pos, measured, 1.5, 0.005)
            ts.append(1e3 * (time.perf_counter() - t0))
        return min(ts)

    ours, ref = best_ms(rts_smooth), best_ms(_filterpy)
    figures.record("rts_smooth, 150 samples", ours, "ms", f"< filterpy's {ref:.1f} / 3")
    assert ours < ref / 3
