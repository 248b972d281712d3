"""Transformation systems: what the forcing term must produce, and what drives a rollout.

Notation (per dimension, tau the duration, z the phase, f the forcing term):

- goal (reach, position): the source paper's DMP with K = alpha beta, D = alpha, and Pastor
  et al.'s (2009) smooth scaling, as movement_primitives' `DMP(smooth_scaling=True)`:
      tau^2 y'' = alpha (beta (g - y) - tau y' - beta (g - y0) z) + f
- goal_velocity (move): Muelling et al. (2013), Eq. 6, as movement_primitives'
  `DMPWithFinalVelocity`: the goal moves along a quintic gm(t) from the start state to
  (g, g', g'') over tau, and stays at g afterwards:
      tau^2 y'' = alpha (beta (gm - y) + tau (gm' - y')) + f + tau^2 gm''

Both are y'' = u - a y - c y' with a = alpha beta / tau^2, c = alpha / tau and an input u
that does not depend on the state, which is what `_integrate.euler_linear` steps.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

Variant = Literal["goal", "goal_velocity"]
VARIANTS: tuple[Variant, ...] = ("goal", "goal_velocity")

# Monomial coefficients (rows: s^0..s^5) of the quintic on s in [0, 1] that meets
# (p(0), p'(0), p''(0), p(1), p'(1), p''(1)) = boundary values, columns in that order.
_QUINTIC = np.linalg.inv(
    np.array(
        [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 2.0, 0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
            [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
            [0.0, 0.0, 2.0, 6.0, 12.0, 20.0],
        ]
    )
)


def moving_goal(
    t_s: np.ndarray,
    tau: float,
    start: tuple[np.ndarray, np.ndarray, np.ndarray],
    goal: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic moving goal gm, gm', gm'' (n, D) at times t_s; held at the goal after tau.

    `start` and `goal` are (position, velocity, acceleration) triples in time units.
    """
    t_s = np.asarray(t_s, dtype=float)
    (y0, v0, a0), (g, gv, ga) = start, goal
    bounds = np.stack([y0, tau * v0, tau**2 * a0, g, tau * gv, tau**2 * ga])  # (6, D)
    coef = _QUINTIC @ bounds  # (6, D) in normalised time
    s = t_s / tau
    powers = s[:, None] ** np.arange(6)
    k = np.arange(6)
    d1 = np.zeros_like(powers)
    d1[:, 1:] = powers[:, :-1] * k[1:]
    d2 = np.zeros_like(powers)
    d2[:, 2:] = powers[:, :-2] * (k[2:] * (k[2:] - 1))
    pos, vel, acc = powers @ coef, d1 @ coef / tau, d2 @ coef / tau**2
    after = t_s > tau + np.finfo(float).eps
    pos[after] = g
    vel[after] = 0.0
    acc[after] = 0.0
    return pos, vel, acc


def target_forces(
    variant: Variant,
    t_s: np.ndarray,
    y: np.ndarray,
    yd: np.ndarray,
    ydd: np.ndarray,
    z: np.ndarray,
    alpha_y: float,
    beta_y: float,
) -> np.ndarray:
    """Forces (n, D) the forcing term must produce so the system reproduces (y, y', y'')."""
    tau = float(t_s[-1] - t_s[0])
    y0, g = y[0], y[-1]
    if variant == "goal":
        spring = beta_y * (g - y) - tau * yd - beta_y * (g - y0) * z[:, None]
        return tau**2 * ydd - alpha_y * spring
    zero = np.zeros_like(g)
    gm, gmd, gmdd = moving_goal(t_s - t_s[0], tau, (y0, yd[0], zero), (g, yd[-1], zero))
    return tau**2 * ydd - alpha_y * (beta_y * (gm - y) + tau * (gmd - yd)) - tau**2 * gmdd


def rollout_input(
    variant: Variant,
    t_s: np.ndarray,
    tau: float,
    forcing: np.ndarray,
    z: np.ndarray,
    start: tuple[np.ndarray, np.ndarray],
    goal: tuple[np.ndarray, np.ndarray],
    alpha_y: float,
    beta_y: float,
) -> np.ndarray:
    """Input u (n, D) at times t_s for y'' = u - a y - c y' (see module docstring)."""
    (y0, v0), (g, gv) = start, goal
    if variant == "goal":
        drive = alpha_y * beta_y * (g - (g - y0) * z[:, None]) + forcing
        return drive / tau**2
    zero = np.zeros_like(g)
    gm, gmd, gmdd = moving_goal(t_s, tau, (y0, v0, zero), (g, gv, zero))
    return (alpha_y * (beta_y * gm + tau * gmd) + forcing) / tau**2 + gmdd
