"""Coasting keeps the hand's recent acceleration: a hand lost while braking or speeding up is
predicted far better than at constant velocity, and a hand at rest does not drift."""

from __future__ import annotations

import numpy as np

from lfd_daemon.config import KalmanConfig
from lfd_daemon.filtering.kalman import MAX_COAST_ACCEL, HandKalman

N = 21
FPS = 30.0


def _hand(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-0.05, -0.1, -0.02], [0.05, 0.0, 0.02], (N, 3)) + [0.0, 0.0, 0.7]


def _track(accel: np.ndarray, noise_m: float, seed: int = 0, t_lost: float = 1.0):
    # noise_m is the depth noise; lateral (pixel) noise is a quarter of it
    """A rigid hand moving at 0.2 m/s along x and accelerating with `accel` from 0.6 s;
    detected until `t_lost`, then coasting 0.2 s. Returns coast errors (m) of every
    landmark, per step, and what constant velocity would have given."""
    rng = np.random.default_rng(seed)
    base = _hand(rng)
    v0 = np.array([0.2, 0.0, 0.0])

    def pos(t: float) -> np.ndarray:
        ta = max(t - 0.6, 0.0)
        return base + v0 * t + 0.5 * accel * ta**2

    kf = HandKalman(KalmanConfig(), N)
    sd = np.array([0.25, 0.25, 1.0]) * max(noise_m, 1e-4)
    std = np.tile(sd, (N, 1))
    ts = np.arange(0, t_lost + 1e-9, 1 / FPS)
    for t in ts:
        kf.step(t, pos(t) + rng.normal(0, 1, (N, 3)) * sd * (noise_m > 0), std)
    p_last, v_last = kf.p.copy(), kf.v.copy()
    errs, cv = [], []
    for j in range(1, 7):
        t = ts[-1] + j / FPS
        out = kf.step(t, None, None)
        assert out.coasting and out.valid
        errs.append(np.linalg.norm(out.pos - pos(t), axis=1))
        cv.append(np.linalg.norm(p_last + v_last * (j / FPS) - pos(t), axis=1))
    return np.array(errs), np.array(cv)


def test_braking_hand_is_predicted_with_its_acceleration():
    accel = np.array([-2.0, 0.5, 0.0])  # m/s², a retreating hand slowing down
    err, cv = _track(accel, noise_m=0.0)
    assert cv[-1].min() > 0.03  # constant velocity misses by ½·a·t² ≈ 4 cm at 0.2 s
    assert err[-1].max() < 0.3 * cv[-1].min()  # the acceleration fades while coasting
    err, cv = _track(accel, noise_m=0.001)  # with noise, still clearly better
    assert np.median(err[-1]) < 0.75 * np.median(cv[-1])


def test_a_hand_at_rest_does_not_drift_while_coasting():
    for seed in range(5):
        err, cv = _track(np.zeros(3), noise_m=0.004, seed=seed)
        # noise turns into little spurious acceleration: hardly worse than constant velocity
        assert np.median(err) < 1.25 * np.median(cv)


def test_coasting_acceleration_is_bounded():
    accel = np.array([30.0, 0.0, 0.0])  # far beyond a hand: a bounded extrapolation
    err, cv = _track(accel, noise_m=0.0)
    kf_bound = 0.5 * MAX_COAST_ACCEL * 0.2**2
    assert np.isfinite(err).all()
    assert err[-1].min() > 0.5 * 30.0 * 0.2**2 * 0.5 - kf_bound - 0.05  # it does not follow 30
