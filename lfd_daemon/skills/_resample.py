"""From a segmenter's `Segment` (camera frame C) to a demonstration in W on a fixed grid.

Every demonstration is resampled onto the same number of samples evenly spaced in time (so in
phase), starting at t = 0, so that a long demonstration does not outweigh a short one in the
accumulated statistics. Positions are cubic-Hermite interpolated with the segment's own
(RTS-smoothed) velocities; accelerations are the gradient of the resampled velocities.
The hand's orientation, when the segment has one, is slerped onto the same grid
(`orientation.orientation_demo`); gaps in its track are held from the nearest tracked sample,
and a segment without any is a constant orientation (it adds no orientation forces).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.errors import InputError
from lfd_daemon.messages import Segment

MIN_DURATION_S = 0.25
MIN_SAMPLES = 8


class SegmentRejected(InputError):
    """A segment that cannot be learned from; the message says why."""


@dataclass(frozen=True, eq=False)
class Demo:
    """One continuous motion in W on the fixed grid: t_s from 0 to duration_s."""

    label: str
    t_s: np.ndarray  # (M,)
    pos: np.ndarray  # (M, 3) m
    vel: np.ndarray  # (M, 3) m/s
    acc: np.ndarray  # (M, 3) m/s²
    quat: np.ndarray | None = None  # (M, 4) hand orientation in W, wxyz; None: constant
    angvel: np.ndarray | None = None  # (M, 3) rad/s, W

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def orientation(self) -> tuple[np.ndarray, np.ndarray]:
        """(M, 4) orientations and (M, 3) angular velocities; identity at rest if untracked."""
        if self.quat is None or self.angvel is None:
            n = len(self.t_s)
            return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 3))
        return self.quat, self.angvel


def to_base(T_base_cam: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, ...]:
    T = np.asarray(T_base_cam, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError("T_base_camera must be a finite 4x4 matrix")
    R, p = T[:3, :3], T[:3, 3]
    return pos @ R.T + p, vel @ R.T


def demo_from_segment(
    seg: Segment,
    T_base_cam: np.ndarray,
    n_samples: int,
    min_duration_s: float = MIN_DURATION_S,
    min_samples: int = MIN_SAMPLES,
) -> Demo:
    """Validate, move into W and resample. Rows with any NaN/inf are dropped first
    (a documented fallback: the segmenter's smoother rarely leaves any), then the length rules
    apply. Raises `SegmentRejected` with the reason."""
    what = f"{seg.label} segment at t={seg.t_start:.3f}s"
    if seg.discrete or seg.t_s is None or seg.pos is None or seg.vel is None:
        raise SegmentRejected(f"{what} has no samples to learn from")
    t = np.asarray(seg.t_s, dtype=float).reshape(-1)
    pos = np.asarray(seg.pos, dtype=float)
    vel = np.asarray(seg.vel, dtype=float)
    if pos.shape != (len(t), 3) or vel.shape != (len(t), 3):
        raise SegmentRejected(f"{what}: t_s, pos, vel shapes {t.shape}, {pos.shape}, {vel.shape}")
    keep = np.isfinite(t) & np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
    t, pos, vel = t[keep], pos[keep], vel[keep]
    quat, angvel = _orientation(seg, keep)
    dropped = int((~keep).sum())
    note = f" after dropping {dropped} non-finite samples" if dropped else ""
    if len(t) < min_samples:
        raise SegmentRejected(f"{what}: {len(t)} samples{note}, need at least {min_samples}")
    if np.any(np.diff(t) <= 0.0):
        raise SegmentRejected(f"{what}: timestamps are not strictly increasing")
    duration = float(t[-1] - t[0])
    if duration < min_duration_s:
        raise SegmentRejected(
            f"{what}: {duration:.3f}s long{note}, need at least {min_duration_s:g}s"
        )
    pos, vel = to_base(T_base_cam, pos, vel)
    t = t - t[0]
    grid = np.linspace(0.0, duration, n_samples)
    pos_r, vel_r = resample_hermite(t, pos, vel, grid)
    demo = Demo(seg.label, grid, pos_r, vel_r, np.gradient(vel_r, grid, axis=0))
    if quat is None or angvel is None:
        return demo
    from lfd_daemon.skills.orientation import orientation_demo  # it imports _learn, this

    q_bc = qt.from_matrix(np.asarray(T_base_cam, dtype=float)[:3, :3])
    R = qt.to_matrix(q_bc)
    o = orientation_demo(t, qt.mul(q_bc, quat), n_samples, angvel @ R.T)
    return dataclasses.replace(demo, quat=o.quat, angvel=o.angvel)


def _orientation(seg: Segment, keep: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The segment's orientation rows that `keep` keeps, untracked rows held (at rest) from
    the nearest tracked one; None when it has none at all."""
    if seg.quat is None or seg.angvel is None:
        return None, None
    q = np.asarray(seg.quat, dtype=float)
    w = np.asarray(seg.angvel, dtype=float)
    if q.shape != (len(keep), 4) or w.shape != (len(keep), 3):
        raise SegmentRejected(f"{seg.label} segment at t={seg.t_start:.3f}s: orientation "
                              f"shapes {q.shape}, {w.shape} for {len(keep)} samples")
    q, w = q[keep], w[keep]
    ok = np.isfinite(q).all(axis=1) & np.isfinite(w).all(axis=1)
    ok &= np.abs(np.linalg.norm(np.where(ok[:, None], q, 0.0), axis=1) - 1.0) < 1e-3
    if not ok.any():
        return None, None
    idx = np.flatnonzero(ok)
    near = idx[np.clip(np.searchsorted(idx, np.arange(len(q))), 0, len(idx) - 1)]
    prev = idx[np.clip(np.searchsorted(idx, np.arange(len(q)), side="right") - 1, 0,
                       len(idx) - 1)]
    src = np.where(np.abs(prev - np.arange(len(q))) <= np.abs(near - np.arange(len(q))),
                   prev, near)
    return qt.normalize(q[src]), np.where(ok[:, None], w, 0.0)  # a held one is at rest


def resample_hermite(
    t: np.ndarray, pos: np.ndarray, vel: np.ndarray, grid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite positions and linearly interpolated velocities at `grid` (within t)."""
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
    dt = (t[i + 1] - t[i])[:, None]
    s = (grid - t[i])[:, None] / dt
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    p = h00 * pos[i] + h10 * dt * vel[i] + h01 * pos[i + 1] + h11 * dt * vel[i + 1]
    v = (1.0 - s) * vel[i] + s * vel[i + 1]
    return p, v
