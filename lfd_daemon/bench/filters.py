"""Per-frame cost of filtering all 21 landmarks (the batched filter against 21 filterpy
filters), and of the orientation stage (hand frame + rotation filter)."""

from __future__ import annotations

import time

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import KalmanConfig, OrientationConfig
from lfd_daemon.filtering.kalman import HandKalman
from lfd_daemon.filtering.rotation import HandOrientation
from lfd_daemon.perception.orientation import PALM, TEMPLATE_RIGHT

N_LANDMARKS = 21


def random_stream(
    rng: np.random.Generator, n: int, frames: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth random hand motion at about 30 Hz with jittered dt and per-axis noise.

    Returns times (F,), measurements (F, n, 3) in metres and their per-axis std (F, n, 3).
    """
    ts = np.cumsum(rng.uniform(0.025, 0.042, frames))
    offsets = rng.uniform(-0.08, 0.08, (n, 3))
    centre = np.stack([0.15 * np.sin(1.3 * ts), 0.1 * np.sin(0.7 * ts + 1.0),
                       0.8 + 0.1 * np.sin(0.5 * ts)], axis=1)
    truth = centre[:, None, :] + offsets[None]
    stds = np.empty_like(truth)
    stds[..., :2] = 0.002 * truth[..., 2:3]
    stds[..., 2] = 0.004 * truth[..., 2] ** 2
    return ts, truth + stds * rng.standard_normal(truth.shape), stds


def _step_ms(step, ts: np.ndarray, zs: np.ndarray, stds: np.ndarray, warmup: int
             ) -> list[float]:
    """Wall time of each call of `step` after `warmup` ones (ms)."""
    dts = []
    for k, (t, z, std) in enumerate(zip(ts, zs, stds, strict=True)):
        t0 = time.perf_counter()
        step(t, z, std)
        if k >= warmup:
            dts.append(1e3 * (time.perf_counter() - t0))
    return dts


def batched_ms(frames: int = 2000, warmup: int = 100, seed: int = 0) -> list[float]:
    """Wall time of each `HandKalman.step` over all 21 landmarks (ms)."""
    ts, zs, stds = random_stream(np.random.default_rng(seed), N_LANDMARKS, frames + warmup)
    kf = HandKalman(KalmanConfig(), N_LANDMARKS)
    return _step_ms(kf.step, ts, zs, stds, warmup)


def batched_ms_per_frame(frames: int = 2000, warmup: int = 100, seed: int = 0) -> float:
    """Median wall time of one `HandKalman.step` over all 21 landmarks (ms)."""
    return float(np.median(batched_ms(frames, warmup, seed)))


def filterpy_ms(frames: int = 500, warmup: int = 20, seed: int = 0) -> list[float]:
    """The same with 21 separate filterpy filters (the reference the issue quotes)."""
    from filterpy.kalman import KalmanFilter

    cfg = KalmanConfig()
    ts, zs, stds = random_stream(np.random.default_rng(seed), N_LANDMARKS, frames + warmup)
    filters = []
    for i in range(N_LANDMARKS):
        f = KalmanFilter(dim_x=6, dim_z=3)
        f.x = np.concatenate([zs[0, i], np.zeros(3)])
        f.P = np.diag(np.concatenate([stds[0, i] ** 2, np.full(3, cfg.init_vel_std_mps**2)]))
        f.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        filters.append(f)
    last = [ts[0]]
    q_unit = np.array([[0.25, 0.5], [0.5, 1.0]])

    def step(t: float, z: np.ndarray, std: np.ndarray) -> None:
        dt = t - last[0]
        last[0] = t
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        Q = np.kron(cfg.accel_std**2 * q_unit * np.array([[dt**4, dt**3], [dt**3, dt**2]]),
                    np.eye(3))
        for i, f in enumerate(filters):
            f.predict(F=F, Q=Q)
            f.update(z[i], R=np.diag(std[i] ** 2))

    return _step_ms(step, ts[1:], zs[1:], stds[1:], warmup)


def turning_hand(rng: np.random.Generator, frames: int) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """A right palm (8.5 cm) turning about all three axes at about 30 Hz, 2 mm landmark noise,
    the other landmarks NaN: times (F,), landmarks (F, 21, 3) and the true frames (F, 4)."""
    ts = np.cumsum(rng.uniform(0.025, 0.042, frames))
    rotvec = np.stack([0.4 * np.sin(1.1 * ts), 0.3 * np.sin(0.8 * ts + 1.0),
                       1.0 * np.sin(0.6 * ts + 2.0)], axis=1)
    truth = qt.exp(rotvec)
    xyz = np.full((frames, 21, 3), np.nan)
    xyz[:, PALM] = (np.einsum("nij,kj->nki", qt.to_matrix(truth), 0.085 * TEMPLATE_RIGHT)
                    + np.array([0.05, 0.0, 0.6]) + rng.normal(0.0, 0.002, (frames, 5, 3)))
    return ts, xyz, truth


def orientation_ms(frames: int = 2000, warmup: int = 100, seed: int = 0) -> list[float]:
    """Wall time of each `HandOrientation.step` (hand frame + filter), in ms."""
    ts, xyz, _ = turning_hand(np.random.default_rng(seed), frames + warmup)
    stage = HandOrientation(OrientationConfig())
    labels = np.zeros(len(ts), int)
    return _step_ms(stage.step, ts, xyz, labels, warmup)


def orientation_ms_per_frame(frames: int = 2000, warmup: int = 100, seed: int = 0) -> float:
    """Median wall time of one `HandOrientation.step` (ms)."""
    return float(np.median(orientation_ms(frames, warmup, seed)))


def run_benchmarks() -> list[Figure]:
    filterpy = Figure.of("filterpy_21_ms", "ms", filterpy_ms())
    return [Figure.of("kalman_21_ms", "ms", batched_ms(), filterpy), filterpy,
            Figure.of("orientation_ms", "ms", orientation_ms())]
