"""How far one path's shape is from another's, whatever their place, size and turn (pure).

Both paths are resampled at equal arc-length steps (so timing does not count), the first is
mapped onto the second by the least-squares similarity (rotation, one scale, translation;
Umeyama 1991, no reflection: a mirrored S is not an S), and the RMS distance left is given as
a share of the second path's length.
"""

from __future__ import annotations

import numpy as np

SAMPLES = 200


def arc_resample(p: np.ndarray, m: int = SAMPLES) -> np.ndarray:
    """(m, D) points of the polyline `p` (N, D) at equal arc-length steps, ends included."""
    p = np.asarray(p, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= 0.0:
        return np.repeat(p[:1], m, axis=0)
    keep = np.concatenate([[True], np.diff(s) > 0])  # standing still adds no length
    s, p = s[keep], p[keep]
    q = np.linspace(0.0, s[-1], m)
    return np.column_stack([np.interp(q, s, p[:, d]) for d in range(p.shape[1])])


def path_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(p, float), axis=0), axis=1).sum())


def similarity_align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`a` (m, D) mapped by the proper similarity that brings it closest to `b` (m, D)."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    d = np.ones(len(S))
    d[-1] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ np.diag(d) @ Vt
    var = float(np.mean(np.sum(A * A, axis=1)))
    c = float(np.sum(S * d)) / var if var > 0 else 1.0
    return mb + c * A @ R.T


def shape_error(a: np.ndarray, b: np.ndarray, m: int = SAMPLES) -> float:
    """RMS distance between `a` aligned onto `b` and `b`, over `b`'s length (a share)."""
    ra, rb = arc_resample(a, m), arc_resample(b, m)
    res = similarity_align(ra, rb) - rb
    return float(np.sqrt(np.mean(np.sum(res * res, axis=1)))) / path_length(rb)


def chord_overshoot(p: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """How far the path goes past its goal or behind its start along start → goal, as a
    share of |goal − start| (0 when it stays between them)."""
    d = np.asarray(goal, float) - np.asarray(start, float)
    length = float(np.linalg.norm(d))
    proj = (np.asarray(p, float) - start) @ d / length
    return max(float(proj.max()) - length, -float(proj.min()), 0.0) / length
