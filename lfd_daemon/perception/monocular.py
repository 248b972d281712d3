"""Metric 3-D hand position from one colour image (pure).

MediaPipe's world landmarks are metric and camera-aligned but centred on the hand; their
absolute scale is a generic hand. Rescale them to the configured hand size (wrist → middle
MCP), then find the translation T that makes their pinhole projection match the 2-D
landmarks. With a = (u - cx)/fx, the projection u = fx (X+Tx)/(Z+Tz) + cx is linear in T:
Tx - a Tz = a Z - X (and likewise for y), 42 equations in 3 unknowns.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.landmarks import MIDDLE_MCP, WRIST


def monocular_landmarks(
    px: np.ndarray, world: np.ndarray, k: Intrinsics, hand_size_m: float
) -> np.ndarray:
    """(21, 3) landmarks in C from pixels (21, 2) and MediaPipe world landmarks (21, 3)."""
    size = np.linalg.norm(world[MIDDLE_MCP] - world[WRIST])
    W = world * (hand_size_m / size) if size > 1e-6 else world
    a = (px[:, 0] - k.cx) / k.fx
    b = (px[:, 1] - k.cy) / k.fy
    n = len(px)
    A = np.zeros((2 * n, 3))
    A[:n, 0] = 1.0
    A[:n, 2] = -a
    A[n:, 1] = 1.0
    A[n:, 2] = -b
    rhs = np.concatenate([a * W[:, 2] - W[:, 0], b * W[:, 2] - W[:, 1]])
    T, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return W + T
