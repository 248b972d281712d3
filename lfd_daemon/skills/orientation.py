"""Quaternion DMP: a skill's orientation beside its position DMP (pure).

Ude et al. (2014), "Orientation in Cartesian space dynamic movement primitives", Eq. 16-17,
in movement_primitives' `CartesianDMP` form, with the position DMP's smooth scaling (Pastor
et al. 2009) and on its canonical system (same phase, basis and resampled grid):

    tau^2 w' = alpha (beta log(g ⊗ q̄) − tau w − beta log(g ⊗ q̄0) z) + f(z),
    q[k+1] = exp(dt w[k+1]) ⊗ q[k],

with q the orientation (wxyz), w its angular velocity in the base frame, log the rotation
vector (twice Ude's quaternion logarithm) and f the forcing term of `_basis`. As in
movement_primitives, f is not scaled by the start → goal rotation (Ude's D_o = I): a scale
per axis of that rotation vector vanishes wherever the demonstration turned little about it.

Several demonstrations: forces are accumulated in each demonstration's start yaw frame
(Rz(ψ0)ᵀ f, ψ0 the start's `yaw`), and a rollout turns them by the new start's yaw, so the
learned orientation change is carried relative to the heading the new motion starts at,
while "up" stays up: a hand frame and the gripper's differ by a fixed rotation, which leaves
the DMP's base-frame rotations unchanged (g ⊗ q̄ is the same for q ⊗ C), but turning by a
whole start frame would map a turn about the vertical onto a tilt. The least-squares
sufficient statistics are the position part's (`Statistics`, `ridge_weights`; on the same
grid even the same A), so absorbing a demonstration never revisits the old ones.

Yaw: the twist about base z of q ⊗ q̄_ref, the reference `DOWN` being the gripper pointing
down and a palm facing down with the fingers along base x (the hand frame of
`perception.orientation`); so it is defined for any orientation but a palm facing up, where
the absolute twist of q itself (the frame's z down) would be singular.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.skills._learn import DmpParams, Statistics, ridge_weights

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # the yaw reference: x along base x, z down
Z = np.array([0.0, 0.0, 1.0])


def yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rad, in (−π, π]) of orientations (..., 4): the twist about base z of
    q ⊗ q̄_DOWN."""
    return qt.swing_twist(qt.mul(q, qt.conj(DOWN)), Z)[0]


def with_yaw(yaw_rad: np.ndarray | float) -> np.ndarray:
    """`DOWN` turned about base z by yaw_rad: (..., 4)."""
    return qt.mul(qt.exp(np.multiply.outer(yaw_rad, Z)), DOWN)


def yaw_frame(q: np.ndarray) -> np.ndarray:
    """Rz(yaw(q)) (3, 3): the frame the forces of a motion starting at q are learned in."""
    c, s = np.cos(float(yaw(q))), np.sin(float(yaw(q)))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class OrientationDemo:
    """One demonstration's orientation on the skill's grid: t_s from 0 to the duration."""

    t_s: np.ndarray  # (M,)
    quat: np.ndarray  # (M, 4) wxyz, sign-continuous
    angvel: np.ndarray  # (M, 3) rad/s, base frame
    angacc: np.ndarray  # (M, 3) rad/s²

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])


@dataclass(frozen=True, eq=False)
class OrientationRollout:
    t_s: np.ndarray  # (n,) from 0
    quat: np.ndarray  # (n, 4) wxyz
    angvel: np.ndarray  # (n, 3) rad/s


def angular_velocity(t_s: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(M, 3) base-frame angular velocity of a sampled orientation path: central differences
    of the rotation between neighbours (one-sided at the ends)."""
    q = qt.continuous(quat)
    r = qt.log(qt.mul(q[1:], qt.conj(q[:-1])))  # (M-1, 3): rotation of each step
    w = np.empty((len(q), 3))
    dt = np.diff(t_s)
    w[0], w[-1] = r[0] / dt[0], r[-1] / dt[-1]
    w[1:-1] = (r[1:] + r[:-1]) / (dt[1:] + dt[:-1])[:, None]
    return w


def orientation_demo(t_s: np.ndarray, quat: np.ndarray, n_samples: int,
                     angvel: np.ndarray | None = None) -> OrientationDemo:
    """Resample an orientation path onto `n_samples` evenly spaced times from 0 (as the
    position demonstrations): slerp between samples, the angular velocity (given, e.g.
    from a filter, or by `angular_velocity`) linearly; the acceleration its gradient."""
    t = np.asarray(t_s, float) - float(t_s[0])
    q = qt.continuous(qt.normalize(quat))
    w = angular_velocity(t, q) if angvel is None else np.asarray(angvel, float)
    grid = np.linspace(0.0, t[-1], n_samples)
    if len(t) == n_samples and np.allclose(t, grid, rtol=0, atol=1e-12):
        qg, wg = q, w  # already on the grid
    else:
        i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
        s = ((grid - t[i]) / (t[i + 1] - t[i]))[:, None]
        step = qt.log(qt.mul(q[i + 1], qt.conj(q[i])))
        qg = qt.continuous(qt.mul(qt.exp(s * step), q[i]))
        wg = (1.0 - s) * w[i] + s * w[i + 1]
    return OrientationDemo(grid, qg, wg, np.gradient(wg, grid, axis=0))


def target_forces(demo: OrientationDemo, z: np.ndarray, alpha_y: float,
                  beta_y: float) -> np.ndarray:
    """Forces (M, 3) in the base frame that make the system reproduce the demonstration."""
    tau = demo.duration_s
    g = demo.quat[-1]
    e = qt.log(qt.mul(g, qt.conj(demo.quat)))
    e0 = e[0]
    spring = beta_y * e - tau * demo.angvel - beta_y * e0 * z[:, None]
    return tau**2 * demo.angacc - alpha_y * spring


def demo_statistics(demo: OrientationDemo, params: DmpParams) -> tuple[np.ndarray, np.ndarray]:
    """(Phi^T Phi, Phi^T F) of one demonstration, forces in its start yaw frame."""
    z, Phi = params.design(demo.t_s / demo.duration_s)
    F = target_forces(demo, z, params.alpha_y, params.beta_y) @ yaw_frame(demo.quat[0])
    return Phi.T @ Phi, Phi.T @ F


def rollout(weights: np.ndarray, params: DmpParams, start: np.ndarray, goal: np.ndarray,
            duration_s: float, run_s: float | None = None) -> OrientationRollout:
    """Orientations from `start` to `goal` (wxyz, base frame) over `duration_s`, Euler steps
    of at most `params.dt_s` that divide the duration (the position rollout's grid) up to
    `run_s` (default the duration), starting at rest."""
    tau = float(duration_s)
    dt = tau / max(1, math.ceil(tau / params.dt_s - 1e-9))
    n = int(round((tau if run_s is None else run_s) / dt))
    t = np.arange(n + 1) * dt
    z, Phi = params.design(t / tau)
    q0 = qt.normalize(start)
    f = (Phi @ weights) @ yaw_frame(q0).T  # forcing term in the base frame, (n+1, 3)
    g = [float(v) for v in qt.normalize(goal)]
    if np.dot(g, q0) < 0.0:
        g = [-v for v in g]
    a, b = params.alpha_y, params.beta_y
    e0 = qt.log1(qt.mul1(g, qt.conj1(q0)))
    drive = (f - a * b * np.outer(z, e0)) / tau**2  # the state-free part of w'
    k_spring, k_damp = a * b / tau**2, a / tau
    quat = np.empty((n + 1, 4))
    angvel = np.zeros((n + 1, 3))
    q = tuple(float(v) for v in q0)
    w = [0.0, 0.0, 0.0]
    quat[0] = q
    for i in range(1, n + 1):
        e = qt.log1(qt.mul1(g, qt.conj1(q)))
        d = drive[i]
        w = [w[j] + dt * (k_spring * e[j] - k_damp * w[j] + d[j]) for j in range(3)]
        q = qt.normalized1(qt.mul1(qt.exp1([dt * v for v in w]), q))
        quat[i] = q
        angvel[i] = w
    return OrientationRollout(t, quat, angvel)


@dataclass(eq=False)
class OrientationDmp:
    """The orientation part of one skill: sufficient statistics and the weights they give."""

    params: DmpParams
    stats: Statistics = field(init=False)

    def __post_init__(self) -> None:
        self.stats = Statistics.empty(self.params.n_weights)

    def absorb(self, demo: OrientationDemo) -> None:
        self.stats = self.stats.plus(*demo_statistics(demo, self.params))

    @property
    def weights(self) -> np.ndarray:
        """(n_weights, 3) forcing-term weights, in a start yaw frame."""
        return ridge_weights(self.stats, self.params.ridge)

    def rollout(self, start: np.ndarray, goal: np.ndarray, duration_s: float,
                run_s: float | None = None) -> OrientationRollout:
        return rollout(self.weights, self.params, start, goal, duration_s, run_s)
