"""The batched hand Kalman filter: equal to filterpy, gating, coasting, re-initialisation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from lfd_daemon.bench.filters import batched_ms_per_frame, random_stream
from lfd_daemon.config import KalmanConfig
from lfd_daemon.filtering.kalman import HandKalman

N = 21


def cv_model(dt: float, accel_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity F and white-acceleration Q in the [x y z vx vy vz] ordering."""
    F = np.eye(6)
    F[:3, 3:] = dt * np.eye(3)
    q = accel_std**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    return F, np.kron(q, np.eye(3))


def test_equals_21_filterpy_filters() -> None:
    cfg = dataclasses.replace(KalmanConfig(), gate_chi2=1e12)  # no gating: filterpy has none
    rng = np.random.default_rng(3)
    ts, zs, stds = random_stream(rng, N, 300)
    zs[0, 5] = np.nan  # a landmark missing at the first detection starts later
    zs[rng.random(zs.shape[:2]) < 0.1] = np.nan
    zs[1:3, 5] = np.nan
    kf = HandKalman(cfg, N)
    refs: list[KalmanFilter | None] = [None] * N
    t_prev = None
    for t, z, std in zip(ts, zs, stds, strict=True):
        out = kf.step(t, z, std)
        F, Q = cv_model(0.0 if t_prev is None else t - t_prev, cfg.accel_std)
        t_prev = t
        for i in range(N):
            zi = None if np.isnan(z[i]).any() else z[i]
            f = refs[i]
            if f is None:
                if zi is None:
                    continue
                f = refs[i] = KalmanFilter(dim_x=6, dim_z=3)
                f.x = np.concatenate([zi, np.zeros(3)])
                f.P = np.diag(np.concatenate([std[i] ** 2, np.full(3, cfg.init_vel_std_mps**2)]))
                f.H = np.hstack([np.eye(3), np.zeros((3, 3))])
                continue
            f.F, f.Q, f.R = F, Q, np.diag(std[i] ** 2)
            f.predict()
            f.update(zi)
        P = kf.covariance()
        for i, f in enumerate(refs):
            if f is None:
                assert not out.tracked[i] and np.isnan(out.pos[i]).all()
                continue
            np.testing.assert_allclose(out.pos[i], f.x[:3], rtol=0, atol=1e-9)
            np.testing.assert_allclose(out.vel[i], f.x[3:], rtol=0, atol=1e-9)
            np.testing.assert_allclose(P[i], f.P, rtol=0, atol=1e-9)
    assert all(f is not None for f in refs)


def test_outlier_is_gated_and_track_survives() -> None:
    kf = HandKalman(KalmanConfig(), 2)
    std = np.full((2, 3), 0.004)
    for k in range(30):
        out = kf.step(k / 30, np.array([[0.1, 0.0, 0.8], [0.0, 0.1, 0.9]]), std)
    out = kf.step(1.0, np.array([[0.1, 0.0, 0.8], [0.0, 0.1, 1.5]]), std)  # landed on background
    assert out.accepted.tolist() == [True, False]
    assert out.valid
    assert abs(out.pos[1, 2] - 0.9) < 0.01
    out = kf.step(1.0 + 1 / 30, np.array([[0.1, 0.0, 0.8], [0.0, 0.1, 0.9]]), std)
    assert out.accepted.all()
    assert abs(out.pos[1, 2] - 0.9) < 0.01


def test_sustained_jump_reinitialises_the_landmark() -> None:
    cfg = KalmanConfig()
    kf = HandKalman(cfg, 1)
    std = np.full((1, 3), 0.004)
    for k in range(30):
        kf.step(k / 30, np.array([[0.0, 0.0, 0.8]]), std)
    accepted = []
    for k in range(30, 30 + cfg.reinit_frames):
        out = kf.step(k / 30, np.array([[0.3, 0.0, 0.8]]), std)
        accepted.append(bool(out.accepted[0]))
    assert accepted == [False] * (cfg.reinit_frames - 1) + [True]
    np.testing.assert_allclose(out.pos[0], [0.3, 0.0, 0.8])
    out = kf.step((31 + cfg.reinit_frames) / 30, np.array([[0.3, 0.0, 0.8]]), std)
    assert out.accepted[0]


def test_jump_at_a_low_frame_rate_reinitialises_after_reinit_s() -> None:
    cfg = dataclasses.replace(KalmanConfig(), accel_std=1.0)  # a gate that stays tight at 6 Hz
    kf = HandKalman(cfg, 1)
    std = np.full((1, 3), 0.004)
    dt = cfg.reinit_s + 0.01
    for k in range(10):
        kf.step(k * dt, np.array([[0.0, 0.0, 0.8]]), std)
    assert not kf.step(10 * dt, np.array([[0.3, 0.0, 0.8]]), std).accepted[0]
    out = kf.step(11 * dt, np.array([[0.3, 0.0, 0.8]]), std)
    assert out.accepted[0] and cfg.reinit_frames > 2  # by time, not by frame count
    np.testing.assert_allclose(out.pos[0], [0.3, 0.0, 0.8])
    np.testing.assert_allclose(out.vel[0], 0.0)


def test_wrong_shapes_are_rejected() -> None:
    kf = HandKalman(KalmanConfig(), 21)
    with pytest.raises(ValueError):
        kf.step(0.0, np.zeros((20, 3)), None)
    with pytest.raises(ValueError):
        kf.step(0.0, np.zeros((21, 3)), np.zeros(21))


def test_coasting_is_bounded_then_lost() -> None:
    cfg = KalmanConfig()
    kf = HandKalman(cfg, 3)
    std = np.full((3, 3), 0.004)
    for k in range(31):
        t = k / 30
        kf.step(t, np.array([[0.5 * t, 0.0, 0.8], [0.0, 0.0, 0.9], [0.1, 0.1, 1.0]]), std)
    t_last = 1.0
    steps = np.arange(1, 40) / 30 + 0.005  # never exactly at the limit
    for dt in steps:
        out = kf.step(t_last + dt, None, None)
        if dt <= cfg.max_coast_s:
            assert out.valid and out.coasting
            assert np.isfinite(out.pos).all()
            assert abs(out.pos[0, 0] - 0.5 * (t_last + dt)) < 0.02  # predicted along
            assert not out.accepted.any()
        else:
            assert not out.valid and not out.coasting
            assert np.isnan(out.pos).all() and np.isnan(out.vel).all()
    out = kf.step(3.0, np.array([[0.2, 0.0, 0.8], [0.0, 0.0, 0.9], [0.1, 0.1, 1.0]]), std)
    assert out.valid and out.accepted.all()
    np.testing.assert_allclose(out.vel, 0.0)  # a new track starts at rest


def test_long_gap_between_detections_starts_a_new_track() -> None:
    kf = HandKalman(KalmanConfig(), 1)
    std = np.full((1, 3), 0.004)
    for k in range(10):
        kf.step(k / 30, np.array([[k / 30, 0.0, 0.8]]), std)
    out = kf.step(5.0, np.array([[0.0, 0.2, 0.8]]), std)
    np.testing.assert_allclose(out.pos[0], [0.0, 0.2, 0.8])
    np.testing.assert_allclose(out.vel[0], 0.0)


def test_nan_rows_and_bad_times_never_give_nan() -> None:
    cfg = KalmanConfig()
    kf = HandKalman(cfg, 4)
    rng = np.random.default_rng(0)
    t = 0.0
    for _ in range(300):
        t += rng.choice([1 / 30, 0.0, -0.01, 1e-9, 0.2])
        z = 0.8 + 0.01 * rng.standard_normal((4, 3))
        z[rng.random(4) < 0.2] = np.nan
        std = np.where(rng.random((4, 3)) < 0.05, 0.0, 0.004)  # zero std is clamped
        out = kf.step(t, None if rng.random() < 0.1 else z, std)
        seen = out.tracked
        assert np.isfinite(out.pos[seen]).all() and np.isfinite(out.vel[seen]).all()
        assert np.isfinite(kf.covariance()[seen]).all()
        assert out.valid == bool(seen.any())


def test_a_landmark_missing_too_long_is_dropped() -> None:
    cfg = KalmanConfig()
    kf = HandKalman(cfg, 2)
    std = np.full((2, 3), 0.004)
    out = None
    for k in range(30):
        z = np.array([[0.0, 0.0, 0.8], [0.1, 0.0, 0.8]])
        if k >= 10:
            z[1] = np.nan
        out = kf.step(k / 25, z, std)  # 25 Hz: no frame exactly at the limit
        assert out.tracked[1] == ((k - 9) / 25 <= cfg.max_coast_s)
    assert out is not None and out.valid and out.tracked[0]


def test_batched_step_within_budget(figures) -> None:
    ms = batched_ms_per_frame(frames=2000)
    figures.record("kalman_21_ms", ms, "ms/frame", "<= 0.2")
    assert ms <= 0.2


@pytest.mark.bench
def test_kalman_benchmarks(figures) -> None:
    from lfd_daemon.bench.filters import run_benchmarks

    result = {f.name: f for f in run_benchmarks()}
    for f in result.values():
        figures.record(f.name, f.median, "ms/frame")
    kalman = result["kalman_21_ms"]
    assert kalman.reference_name == "filterpy_21_ms"
    assert kalman.median < result["filterpy_21_ms"].median and kalman.ratio < 1.0
