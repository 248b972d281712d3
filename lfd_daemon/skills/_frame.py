"""The canonical frame of one demonstration, in which demonstrations with different starts and
goals share one shape.

Origin at the start, x along start -> goal, y = normalise(up x x), z = x × y with up = W's z
(so z is the part of "up" orthogonal to the motion), all scaled by |goal - start|. Fallbacks
(DESIGN.md, Skills): when start -> goal is within 10° of W's z, up = W's x instead; when
|goal - start| < 2 cm the direction is noise, so no rotation and a fixed scale of 2 cm (not
metres: the statistics of one skill then stay in one unit and the scale is continuous at the
threshold). The DMP equations are linear, so forces and weights map by the same similarity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_SPAN_M = 0.02
VERTICAL_DEG = 10.0


@dataclass(frozen=True, eq=False)
class CanonicalFrame:
    """p_W = origin + scale * R @ p_c; R's columns are the canonical axes in W."""

    origin: np.ndarray  # (3,) m
    R: np.ndarray  # (3, 3)
    scale_m: float

    def point_to(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p) - self.origin) @ self.R / self.scale_m

    def vector_to(self, v: np.ndarray) -> np.ndarray:
        return np.asarray(v) @ self.R / self.scale_m

    def point_from(self, p_c: np.ndarray) -> np.ndarray:
        return self.origin + self.scale_m * np.asarray(p_c) @ self.R.T

    def vector_from(self, v_c: np.ndarray) -> np.ndarray:
        return self.scale_m * np.asarray(v_c) @ self.R.T


def canonical_frame(start: np.ndarray, goal: np.ndarray) -> CanonicalFrame:
    start = np.asarray(start, dtype=float)
    d = np.asarray(goal, dtype=float) - start
    span = float(np.linalg.norm(d))
    if not span >= MIN_SPAN_M:  # also catches NaN
        return CanonicalFrame(start, np.eye(3), MIN_SPAN_M)
    x = d / span
    up = np.array([0.0, 0.0, 1.0])
    if abs(x @ up) > math.cos(math.radians(VERTICAL_DEG)):
        up = np.array([1.0, 0.0, 0.0])
    y = np.cross(up, x)
    y /= np.linalg.norm(y)
    return CanonicalFrame(start, np.column_stack([x, y, np.cross(x, y)]), span)
