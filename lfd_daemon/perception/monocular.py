"""Metric 3-D hand position from one colour image (pure).

MediaPipe's world landmarks are metric and camera-aligned but centred on the hand; their
absolute scale is a generic hand. Rescale them to the configured hand size (wrist → middle
MCP), then find the translation T that makes their pinhole projection match the 2-D
landmarks. With a = (u - cx)/fx, the projection u = fx (X+Tx)/(Z+Tz) + cx is linear in T:
Tx - a Tz = a Z - X (and likewise for y), 42 equations in 3 unknowns.

That fit is only as good as the world hand's shape. On hands seen at some 30-40 px from
wrist to middle MCP (the synthetic recordings, and any hand an arm's length from a 424×240
camera) MediaPipe's world hand is often far off: flat open hands come out tilted by 30-45°,
palms 2 cm wide, fingertips 3 cm nearer than the palm, and the fit then lands 10-45 % too
near. So the world fit is kept only when it reproduces the 2-D landmarks (reprojection RMS
within `CONSISTENT_FRAC` of the wrist → middle-MCP span); otherwise the depth comes from the
apparent size alone: z = f·hand_size / (wrist → middle MCP in pixels), every landmark at its
own pixel at that depth (a hand facing the camera).
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.landmarks import MIDDLE_MCP, WRIST

CONSISTENT_FRAC = 0.02


def monocular_landmarks(
    px: np.ndarray, world: np.ndarray, k: Intrinsics, hand_size_m: float
) -> np.ndarray:
    """(21, 3) landmarks in C from pixels (21, 2) and MediaPipe world landmarks (21, 3)."""
    a = (px[:, 0] - k.cx) / k.fx
    b = (px[:, 1] - k.cy) / k.fy
    fitted = _world_fit(a, b, world, hand_size_m)
    span = np.hypot(a[MIDDLE_MCP] - a[WRIST], b[MIDDLE_MCP] - b[WRIST])  # at z = 1
    if span < 1e-6:
        return fitted
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.hypot(fitted[:, 0] / fitted[:, 2] - a, fitted[:, 1] / fitted[:, 2] - b)
    if np.all(fitted[:, 2] > 0) and np.sqrt(np.mean(res**2)) <= CONSISTENT_FRAC * span:
        return fitted
    z = hand_size_m / span
    return np.column_stack([a * z, b * z, np.full(len(px), z)])


def _world_fit(a: np.ndarray, b: np.ndarray, world: np.ndarray, hand_size_m: float) -> np.ndarray:
    """The rescaled world hand translated so its projection best matches (a, b)."""
    size = np.linalg.norm(world[MIDDLE_MCP] - world[WRIST])
    W = world * (hand_size_m / size) if size > 1e-6 else world
    n = len(a)
    A = np.zeros((2 * n, 3))
    A[:n, 0] = 1.0
    A[:n, 2] = -a
    A[n:, 1] = 1.0
    A[n:, 2] = -b
    rhs = np.concatenate([a * W[:, 2] - W[:, 0], b * W[:, 2] - W[:, 1]])
    T, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return W + T
