"""Cubic Hermite segments that turn 30 Hz position+velocity targets into a 1 kHz reference.

Each new target k defines the cubic through (p_{k-1}, v_{k-1}) at t_k − Δ and (p_k, v_k) at
t_k (Δ from the sender's timestamps, t_k its send time on the sim clock: sent plus the least
latency seen, so delivery jitter does not shift the path in time). The loop runs
ahead of the last target, so it evaluates that cubic beyond its end, for one more period,
and then continues at constant velocity (the deadman bounds how long). Extrapolating the
cubic predicts the path's curvature, so the reference leads neither too little (holding 30 Hz
targets costs 16 mm, linear interpolation 7.7 mm RMS, DESIGN.md) nor jumps; the small steps
where one cubic hands over to the next are smoothed by the `safety.ReferenceShaper`.
"""

from __future__ import annotations

import math

import numpy as np


class HermiteSegment:
    """p(s) = c0 + c1 s + c2 s² + c3 s³ for s = t − t0 in [0, 2T]; linear beyond 2T.

    The cubic past T predicts the path until the next target; a segment whose acceleration
    exceeds `a_max` (targets that jump) is not one the reference can follow, and its cubic
    past T swings back by tens of mm, so it continues linearly from T instead.
    """

    def __init__(self, a_max: float = math.inf) -> None:
        self.a_max = a_max
        self.c = np.zeros((4, 3))
        self.t0 = 0.0
        self.s_end = 1.0
        self.p_end = np.zeros(3)
        self.v_end = np.zeros(3)
        self._B = np.zeros((3, 4))
        self._B[0, 0] = self._B[1, 1] = 1.0
        self._B[2, 2] = 2.0
        self._pva = np.zeros((3, 3))

    def set(
        self, t0: float, T: float, p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray
    ) -> None:
        """Fit the cubic with p(0) = p0, p'(0) = v0, p(T) = p1, p'(T) = v1."""
        dp = p1 - p0
        c = self.c
        c[0] = p0
        c[1] = v0
        c[2] = (3.0 * dp - (2.0 * v0 + v1) * T) / T**2
        c[3] = (-2.0 * dp + (v0 + v1) * T) / T**3
        self.t0 = t0
        a0, a_end = 2.0 * c[2], 2.0 * c[2] + 12.0 * c[3] * T  # a(s) is linear in s
        feasible = max(float(a0 @ a0), float(a_end @ a_end)) <= self.a_max**2
        self.s_end = 2.0 * T if feasible else T
        self._basis(self.s_end)
        np.dot(self._B, c, out=self._pva)
        self.p_end[:] = self._pva[0]
        self.v_end[:] = self._pva[1]

    def hold(self, t0: float, p: np.ndarray) -> None:
        """A segment that stays at p."""
        self.c[:] = 0.0
        self.c[0] = p
        self.t0, self.s_end = t0, 0.0
        self.p_end[:] = p
        self.v_end[:] = 0.0

    def _basis(self, s: float) -> None:
        B = self._B
        B[0, 1] = s
        B[0, 2] = s * s
        B[0, 3] = s * s * s
        B[1, 2] = 2.0 * s
        B[1, 3] = 3.0 * s * s
        B[2, 3] = 6.0 * s

    def eval(self, t: float) -> np.ndarray:
        """Rows position, velocity, acceleration (3, 3) at time t; valid until the next call."""
        s = t - self.t0
        pva = self._pva
        if s >= self.s_end:
            np.multiply(self.v_end, s - self.s_end, out=pva[0])
            pva[0] += self.p_end
            pva[1] = self.v_end
            pva[2] = 0.0
            return pva
        self._basis(max(s, 0.0))
        np.dot(self._B, self.c, out=pva)
        return pva


def minimum_jerk(
    t: np.ndarray, p0: np.ndarray, p1: np.ndarray, duration_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk path p0 → p1 (Flash & Hogan 1985): positions, velocities, accelerations.

    Peak speed is 1.875·|p1 − p0| / duration_s. t is (N,); results are (N, 3).
    """
    tau = np.clip(np.asarray(t, dtype=float) / duration_s, 0.0, 1.0)[:, None]
    d = (np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float))[None, :]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration_s
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration_s**2
    return p0 + s * d, ds * d, dds * d
