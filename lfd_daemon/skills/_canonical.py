"""Canonical system: one phase variable shared by X, Y and Z.

The phase decays as z(s) = exp(-alpha_z * s) in normalised time s = t / tau, from 1 at the
start to `final_phase` at s = 1 (Ijspeert et al. 2013, Eq. 2.2, in closed form).
"""

from __future__ import annotations

import math

import numpy as np


def alpha_z(final_phase: float) -> float:
    """The decay rate that brings the phase from 1 to `final_phase` at the end of the motion."""
    if not 0.0 < final_phase < 1.0:
        raise ValueError(f"final phase must be in (0, 1), got {final_phase}")
    return -math.log(final_phase)


def phase(s: np.ndarray, alpha: float) -> np.ndarray:
    """Phase at normalised times `s` (t / tau); keeps decaying for s > 1."""
    return np.exp(-alpha * np.asarray(s, dtype=float))
