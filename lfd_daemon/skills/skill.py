"""One learned skill: its sufficient statistics, the demonstrations it absorbed, rollouts.

A rollout maps the canonical shape onto the new start -> goal by the same similarity that
took each demonstration into its canonical frame, then steps the transformation system at
`dt_s` (forcing term precomputed on the whole phase grid, Euler steps in block closed form).
Beside it, on the same canonical system and grid, a quaternion DMP of the hand's orientation
(`orientation`), learned from the same demonstrations into the same kind of statistics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.errors import InputError
from lfd_daemon.skills._frame import canonical_frame
from lfd_daemon.skills._integrate import euler_linear
from lfd_daemon.skills._learn import DmpParams, Statistics, demo_statistics, ridge_weights
from lfd_daemon.skills._resample import Demo
from lfd_daemon.skills._transform import Variant, rollout_input
from lfd_daemon.skills.orientation import (
    OrientationDemo,
    OrientationDmp,
    OrientationRollout,
    yaw,
)
from lfd_daemon.skills.orientation import demo_statistics as orientation_demo_statistics

SETTLE_POS_M = 1e-3  # DESIGN.md, Skills: settled when |y - g| < 1 mm and |y'| < 1 mm/s
SETTLE_VEL_MPS = 1e-3
SETTLE_EXTRA_S = 1.0  # ... or at T + 1 s
SETTLE_ANGLE_RAD = 1e-3  # with an orientation: also within 0.06° of it, turning < 0.06°/s
SETTLE_ANGVEL_RADPS = 1e-3


@dataclass(frozen=True, eq=False)
class DemoRecord:
    """What a skill keeps of one demonstration it absorbed (W, SI units)."""

    demo: int  # index of the demonstration (its demos/NNN.npz)
    start: np.ndarray
    goal: np.ndarray
    start_velocity: np.ndarray
    goal_velocity: np.ndarray
    duration_s: float
    start_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    goal_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    @classmethod
    def of(cls, demo: Demo, index: int) -> DemoRecord:
        p, v = demo.pos, demo.vel  # copies: a record must not alias the stored demonstration
        q = demo.orientation()[0]
        return cls(index, p[0].copy(), p[-1].copy(), v[0].copy(), v[-1].copy(), demo.duration_s,
                   q[0].copy(), q[-1].copy())

    @property
    def yaw_change(self) -> float:
        """The hand's turn about the vertical from start to goal (rad, in (−π, π])."""
        return _wrap(float(yaw(self.goal_quat)) - float(yaw(self.start_quat)))

    def canonical_velocities(self) -> tuple[np.ndarray, np.ndarray]:
        """tau * velocity in the canonical frame: dimensionless, so it transfers."""
        frame = canonical_frame(self.start, self.goal)
        k = self.duration_s
        return k * frame.vector_to(self.start_velocity), k * frame.vector_to(self.goal_velocity)


@dataclass(frozen=True, eq=False)
class Rollout:
    t_s: np.ndarray  # (n,) from 0
    pos: np.ndarray  # (n, 3) m, W
    vel: np.ndarray  # (n, 3) m/s, W
    quat: np.ndarray | None = None  # (n, 4) wxyz, W: when an orientation was asked for
    angvel: np.ndarray | None = None  # (n, 3) rad/s, W


@dataclass(eq=False)
class Skill:
    """A DMP of one MTM motion: "goal" for reach/position, "goal_velocity" for move."""

    name: str
    variant: Variant
    params: DmpParams
    stats: Statistics = field(init=False)
    records: list[DemoRecord] = field(default_factory=list)
    orientation: OrientationDmp = field(init=False)
    _weights: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.stats = Statistics.empty(self.params.n_weights)
        self.orientation = OrientationDmp(self.params)

    @property
    def count(self) -> int:
        return self.stats.count

    @property
    def weights(self) -> np.ndarray:
        """Forcing-term weights (n_weights, 3) in the canonical frame."""
        if self._weights is None:
            self._weights = ridge_weights(self.stats, self.params.ridge)
        return self._weights

    def absorb(self, demo: Demo, index: int) -> None:
        A, b = demo_statistics(demo, self.variant, self.params)
        self.set_state(self.stats.plus(A, b), [*self.records, DemoRecord.of(demo, index)],
                       self.orientation.stats.b + orientation_statistics(demo, self.params))

    def set_state(self, stats: Statistics, records: list[DemoRecord],
                  orientation_b: np.ndarray | None = None) -> None:
        """`orientation_b`: the orientation part's Phi^T F (its Phi^T Phi is `stats.A`, the
        same grid); None: the demonstrations turned the hand by nothing (an old file)."""
        b = np.zeros_like(stats.b) if orientation_b is None else orientation_b
        self.stats, self.records, self._weights = stats, records, None
        self.orientation.stats = Statistics(stats.A, b, stats.count)

    def reset(self) -> None:
        self.set_state(Statistics.empty(self.params.n_weights), [])

    def yaw_change(self) -> float:
        """The mean turn about the vertical of the demonstrations, start to goal (rad)."""
        if not self.records:
            raise InputError(f"skill {self.name!r} has not absorbed any demonstration")
        return float(np.mean([r.yaw_change for r in self.records]))

    def defaults(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Mean duration and mean dimensionless (tau v) start and goal velocities."""
        if not self.records:
            raise InputError(f"skill {self.name!r} has not absorbed any demonstration")
        vs = np.array([r.canonical_velocities() for r in self.records])
        duration = float(np.mean([r.duration_s for r in self.records]))
        return duration, vs[:, 0].mean(axis=0), vs[:, 1].mean(axis=0)

    def rollout(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        duration_s: float | None = None,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        start_quat: np.ndarray | None = None,
        goal_quat: np.ndarray | None = None,
    ) -> Rollout:
        """Roll out from `start` (at `start_velocity`) to `goal`; defaults from the demos.
        With `start_quat` and `goal_quat` (wxyz, W) the orientation part too, on the same grid
        (it starts at rest).

        goal: runs until settled (the orientation too) or T + 1 s. goal_velocity: ends at T
        with `goal_velocity`.
        """
        mean_T, v0_c, gv_c = self.defaults()
        tau = mean_T if duration_s is None else float(duration_s)
        start = np.asarray(start, dtype=float)
        goal = np.asarray(goal, dtype=float)
        if not (math.isfinite(tau) and tau > 0.0):
            raise InputError(f"duration must be a positive number of seconds, got {tau}")
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            raise InputError("start and goal must be finite")
        if goal_velocity is not None and self.variant == "goal":
            raise InputError(f"skill {self.name!r} ends at rest; it takes no goal velocity")
        frame = canonical_frame(start, goal)
        v0 = frame.vector_from(v0_c) / tau if start_velocity is None else start_velocity
        gv = frame.vector_from(gv_c) / tau if goal_velocity is None else goal_velocity
        if self.variant == "goal":
            gv = np.zeros(3)
        v0, gv = np.asarray(v0, dtype=float), np.asarray(gv, dtype=float)

        p = self.params
        n = max(1, math.ceil(tau / p.dt_s - 1e-9))
        h = tau / n
        n_total = n + (math.ceil(SETTLE_EXTRA_S / h - 1e-9) if self.variant == "goal" else 0)
        t = h * np.arange(n_total + 1)
        z, Phi = p.design(t[1:] / tau)  # Euler takes the phase at the end of each step
        forcing = frame.vector_from(Phi @ self.weights)
        u = rollout_input(self.variant, t[1:], tau, forcing, z, (start, v0), (goal, gv),
                          p.alpha_y, p.beta_y)
        y, v = euler_linear(start, v0, u, h, p.alpha_y * p.beta_y / tau**2, p.alpha_y / tau)
        rq: OrientationRollout | None = None
        if start_quat is not None and goal_quat is not None:
            rq = self.orientation.rollout(start_quat, goal_quat, tau, float(t[-1]))
        end = n_total
        if self.variant == "goal":
            settled = (np.linalg.norm(y[n:] - goal, axis=1) < SETTLE_POS_M) & (
                np.linalg.norm(v[n:], axis=1) < SETTLE_VEL_MPS
            )
            if rq is not None:
                settled &= (qt.angle(rq.quat[n:], qt.normalize(goal_quat)) < SETTLE_ANGLE_RAD) & (
                    np.linalg.norm(rq.angvel[n:], axis=1) < SETTLE_ANGVEL_RADPS)
            end = n + int(np.argmax(settled)) if settled.any() else n_total
        k = end + 1
        if rq is None:
            return Rollout(t[:k], y[:k], v[:k])
        return Rollout(t[:k], y[:k], v[:k], rq.quat[:k], rq.angvel[:k])

    def reproduction_rmse(self, demos: dict[int, Demo]) -> float:
        """RMS distance (m) between each stored demonstration and the rollout to its start,
        goal, velocities and duration, at the demonstration's samples."""
        sq: list[np.ndarray] = []
        for r in self.records:
            demo = demos.get(r.demo)
            if demo is None:
                continue
            gv = r.goal_velocity if self.variant == "goal_velocity" else None
            ro = self.rollout(r.start, r.goal, r.duration_s, r.start_velocity, gv)
            fit = np.column_stack([np.interp(demo.t_s, ro.t_s, ro.pos[:, d]) for d in range(3)])
            sq.append(np.sum((fit - demo.pos) ** 2, axis=1))
        return float(np.sqrt(np.mean(np.concatenate(sq)))) if sq else float("nan")


def orientation_statistics(demo: Demo, params: DmpParams) -> np.ndarray:
    """Phi^T F of a demonstration's orientation (its Phi^T Phi is the position part's)."""
    q, w = demo.orientation()  # already on the grid and sign-continuous
    od = OrientationDemo(demo.t_s, q, w, np.gradient(w, demo.t_s, axis=0))
    return orientation_demo_statistics(od, params)[1]


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)
