"""Unit quaternions (w, x, y, z), vectorised over leading axes (pure).

Rotation vectors r = θ·axis map to quaternions by exp(r) = (cos θ/2, sin θ/2 · axis) and back
by `log`, which returns the shortest rotation (q and −q are the same rotation). Composition
`mul(a, b)` applies b first, then a, as matrices do: to_matrix(mul(a, b)) = A @ B.
The `...1` functions do the same for one quaternion in plain floats, for step-by-step loops
(a few hundred nanoseconds where numpy's per-call overhead costs microseconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_SMALL = 1e-8  # below this angle (rad), sin(θ/2)/θ is its Taylor series


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (..., 4) arrays."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def conj(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def exp(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) → unit quaternions (..., 4)."""
    r = np.asarray(r, float)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    small = theta < _SMALL
    k = np.where(small, 0.5 - theta**2 / 48.0, np.sin(0.5 * theta) / np.where(small, 1.0, theta))
    return np.concatenate([np.cos(0.5 * theta), k * r], axis=-1)


def log(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) → the shortest rotation vectors (..., 3), |r| ≤ π."""
    q = np.asarray(q, float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    small = s < _SMALL
    k = np.where(small, 2.0 / np.maximum(q[..., :1], _SMALL), theta / np.where(small, 1.0, s))
    return v * k


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between a and b, in [0, π]."""
    return np.linalg.norm(log(mul(a, conj(b))), axis=-1)


def _matrix_map() -> np.ndarray:
    """(16, 9): R.ravel() = (q ⊗ q).ravel() @ this, for unit q (R's entries are quadratic
    forms in q), so a batch of matrices is one product."""
    basis = np.eye(4)
    out = np.empty((16, 9))
    for i in range(4):
        for j in range(4):
            # symmetric part of the bilinear form; polarisation of the quadratic entries
            a, b = basis[i], basis[j]
            out[4 * i + j] = 0.25 * (_slow_matrix(a + b) - _slow_matrix(a - b)).ravel()
    return out


def _slow_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


_MATRIX_MAP = _matrix_map()


def swing_twist(q: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles (rad) of q's twist about the unit `axis` (signed, in (−π, π]) and of the swing
    that remains (in [0, π]): q = swing ⊗ twist."""
    q = np.asarray(q, float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    along = q[..., 1:] @ np.asarray(axis, float)
    twist = 2.0 * np.arctan2(along, q[..., 0])
    twist = np.where(twist > np.pi, twist - 2.0 * np.pi, twist)
    tq = exp(twist[..., None] * np.asarray(axis, float))
    return twist, np.linalg.norm(log(mul(q, conj(tq))), axis=-1)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions → (..., 3, 3) rotation matrices."""
    q = np.asarray(q, float)
    outer = (q[..., :, None] * q[..., None, :]).reshape(*q.shape[:-1], 16)
    return (outer @ _MATRIX_MAP).reshape(*q.shape[:-1], 3, 3)


def from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) quaternions with w ≥ 0 (Shepperd's method:
    the largest of the four diagonal combinations is the well-conditioned one)."""
    R = np.asarray(R, float)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cand = np.stack([
        np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], -1),
        np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + 2 * R[..., 0, 0] - tr,
                  R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0],
                  1 + 2 * R[..., 1, 1] - tr, R[..., 1, 2] + R[..., 2, 1]], -1),
        np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0],
                  R[..., 1, 2] + R[..., 2, 1], 1 + 2 * R[..., 2, 2] - tr], -1),
    ], -2)  # row i is 4·q_i·q; its i-th entry 4·q_i² is largest for the best row
    best = np.argmax(np.stack([1 + tr, 1 + 2 * R[..., 0, 0] - tr, 1 + 2 * R[..., 1, 1] - tr,
                               1 + 2 * R[..., 2, 2] - tr], -1), axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = normalize(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v (..., 3) rotated by q."""
    return np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, float))


def continuous(q: np.ndarray) -> np.ndarray:
    """A sequence (N, 4) with each sign chosen nearest the previous finite one (no jumps to
    −q); NaN rows stay NaN."""
    q = np.array(q, float)
    idx = np.flatnonzero(np.isfinite(q).all(axis=1))
    v = q[idx]
    # each flip against the previous raw row flips every later row once more
    flips = np.logical_xor.accumulate(np.sum(v[1:] * v[:-1], axis=1) < 0.0)
    v[1:][flips] *= -1.0
    q[idx] = v
    return q


def mul1(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def conj1(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[0], -q[1], -q[2], -q[3])


def normalized1(q: Sequence[float]) -> tuple[float, float, float, float]:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def exp1(r: Sequence[float]) -> tuple[float, float, float, float]:
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = 0.5 - th * th / 48.0 if th < 1e-8 else math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), k * r[0], k * r[1], k * r[2])


def log1(q: Sequence[float]) -> list[float]:
    """The shortest rotation vector of q (q and −q alike)."""
    w, x, y, z = q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 / max(w, 1e-8) if s < 1e-8 else 2.0 * math.atan2(s, w) / s
    return [k * x, k * y, k * z]
