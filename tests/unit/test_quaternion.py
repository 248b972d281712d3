"""Quaternion helpers (wxyz) against scipy's Rotation (xyzw), on random rotations."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from lfd_daemon import quaternion as qt

RNG = np.random.default_rng(0)
ROTVECS = np.concatenate([RNG.normal(size=(200, 3)), RNG.normal(size=(5, 3)) * 1e-10,
                          [[np.pi, 0.0, 0.0], [0.0, 0.0, 0.0]]])


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def test_exp_log_matrix_agree_with_scipy() -> None:
    q = qt.exp(ROTVECS)
    ref = Rotation.from_rotvec(ROTVECS)
    assert np.allclose(qt.to_matrix(q), ref.as_matrix(), atol=1e-12)
    assert np.allclose(np.abs(q), np.abs(np.roll(ref.as_quat(), 1, axis=-1)), atol=1e-12)
    back = qt.log(q)
    assert np.allclose(qt.to_matrix(qt.exp(back)), ref.as_matrix(), atol=1e-12)
    assert np.all(np.linalg.norm(back, axis=1) <= np.pi + 1e-12)
    assert np.allclose(qt.log(-q), back, atol=1e-9)  # −q is the same rotation


def test_mul_from_matrix_rotate_angle() -> None:
    a, b = qt.exp(ROTVECS[:100]), qt.exp(ROTVECS[100:200])
    assert np.allclose(qt.to_matrix(qt.mul(a, b)), qt.to_matrix(a) @ qt.to_matrix(b), atol=1e-12)
    assert np.allclose(qt.angle(qt.from_matrix(qt.to_matrix(a)), a), 0.0, atol=1e-7)
    v = RNG.normal(size=(100, 3))
    assert np.allclose(qt.rotate(a, v), _scipy(a).apply(v), atol=1e-12)
    ref = (_scipy(a) * _scipy(b).inv()).magnitude()
    assert np.allclose(qt.angle(a, b), ref, atol=1e-9)
    assert np.allclose(qt.mul(a, qt.conj(a)), [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_continuous_picks_the_nearer_sign_across_gaps() -> None:
    q = qt.exp(np.outer(np.linspace(0.0, 6.0, 50), [0.0, 0.0, 1.0]))  # past 2π: w changes sign
    flipped = q * np.where(RNG.random(50) < 0.5, -1.0, 1.0)[:, None]
    flipped[10:13] = np.nan
    out = qt.continuous(flipped)
    ok = np.isfinite(out).all(axis=1)
    assert np.all(np.isnan(out[10:13]))
    assert np.all(np.sum(out[ok][1:] * out[ok][:-1], axis=1) > 0.0)
    assert np.allclose(qt.angle(out[ok], q[ok]), 0.0, atol=1e-9)


def test_swing_twist_splits_a_rotation_about_an_axis() -> None:
    z = np.array([0.0, 0.0, 1.0])
    twist_in, tilt = RNG.uniform(-3.0, 3.0, 50), RNG.uniform(0.0, 1.2, 50)
    tilt_axis = np.column_stack([np.cos(twist_in), np.sin(twist_in), np.zeros(50)])
    q = qt.mul(qt.exp(tilt[:, None] * tilt_axis), qt.exp(twist_in[:, None] * z))
    twist, swing = qt.swing_twist(q, z)
    assert np.allclose(twist, twist_in, atol=1e-9) and np.allclose(swing, tilt, atol=1e-9)
    twist, swing = qt.swing_twist(-q, z)  # the sign of q does not matter
    assert np.allclose(twist, twist_in, atol=1e-9) and np.allclose(swing, tilt, atol=1e-9)


def test_float_versions_equal_the_array_ones() -> None:
    for r1, r2 in zip(ROTVECS[:50], ROTVECS[50:100], strict=True):
        a, b = qt.exp(r1), qt.exp(r2)
        assert np.allclose(qt.exp1(r1), a, atol=1e-15)
        assert np.allclose(qt.log1(a), qt.log(a), atol=1e-12)
        assert np.allclose(qt.log1(-a), qt.log(a), atol=1e-12)
        assert np.allclose(qt.mul1(a, b), qt.mul(a, b), atol=1e-15)
        assert np.allclose(qt.conj1(a), qt.conj(a), atol=0)
        assert np.allclose(qt.normalized1(2.0 * a), a, atol=1e-15)
    assert np.allclose(qt.log1(qt.exp1([1e-12, 0.0, 0.0])), [1e-12, 0.0, 0.0], atol=1e-20)
