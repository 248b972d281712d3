"""MediaPipe hand landmark indices and the skeleton, and the tracked-point definitions."""

from __future__ import annotations

import numpy as np

WRIST = 0
THUMB_TIP = 4
INDEX_MCP, INDEX_DIP, INDEX_TIP = 5, 7, 8
MIDDLE_MCP = 9
TIPS = np.array([4, 8, 12, 16, 20])
DIPS = np.array([3, 7, 11, 15, 19])

NAMES = (
    "wrist", "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)  # fmt: skip

# The 21-point skeleton, as MediaPipe's HAND_CONNECTIONS.
CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
    (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17),
    (17, 18), (18, 19), (19, 20),
)  # fmt: skip

# Tracked point = weights over the 21 landmarks: linear, so the filtered landmarks' velocities
# give the point's velocity with the same weights.
_POINTS = {
    "index_tip": {INDEX_TIP: 1.0},
    "pinch": {THUMB_TIP: 0.5, INDEX_TIP: 0.5},
    "palm": {0: 0.2, 5: 0.2, 9: 0.2, 13: 0.2, 17: 0.2},
    "wrist": {WRIST: 1.0},
}


def point_weights(point: str) -> np.ndarray:
    """(21,) weights of the tracked point over the landmarks."""
    w = np.zeros(21)
    for i, v in _POINTS[point].items():
        w[i] = v
    return w


def aperture_m(landmarks: np.ndarray) -> float:
    """Thumb tip → index tip distance (m) of (21, 3) landmarks: the pinch's opening; NaN when
    either tip is missing."""
    return float(np.linalg.norm(landmarks[THUMB_TIP] - landmarks[INDEX_TIP]))


def apertures_m(landmarks: np.ndarray) -> np.ndarray:
    """`aperture_m` of (N, 21, 3) landmarks at once: (N,)."""
    return np.linalg.norm(landmarks[:, THUMB_TIP] - landmarks[:, INDEX_TIP], axis=-1)
