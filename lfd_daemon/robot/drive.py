"""Drive a `PandaSim` in-process with a minimum-jerk path sent as 30 Hz targets.

For tests, benchmarks and scripted scenes (the learned skills drive the sim over Zenoh in
`execute`). Targets carry the path's position and velocity, stamped with the sim clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.interpolation import minimum_jerk
from lfd_daemon.robot.sim import PandaSim


@dataclass(frozen=True, eq=False)
class Trace:
    """Per control step (1 kHz): time, the stated path, the reference, the TCP, torques, q."""

    t: np.ndarray  # (N,)
    path: np.ndarray  # (N, 3)
    x_ref: np.ndarray  # (N, 3)
    x_tcp: np.ndarray  # (N, 3)
    tau: np.ndarray  # (N, 7)
    q: np.ndarray  # (N, 7)
    gripper_width: np.ndarray  # (N,)


class Driver:
    """Sends targets with increasing sequence numbers; records a `Trace` per motion."""

    def __init__(self, sim: PandaSim, rate_hz: float = 30.0, jitter_s: float = 0.0,
                 seed: int = 0) -> None:
        self.sim = sim
        self.period_s = 1.0 / rate_hz
        self.seq = 0
        self.jitter_s = jitter_s  # each target arrives up to this much late (uniform)
        self._rng = np.random.default_rng(seed)
        self._in_flight: list[tuple[float, Target]] = []

    def send(self, pos: np.ndarray, vel: np.ndarray, quat_wxyz: np.ndarray, width: float) -> None:
        """Stamp a target with the sim clock and put it on the (jittery) wire."""
        self.seq += 1
        t = self.sim.t
        target = Target(self.seq, t, TargetKind.POSE, pos, quat_wxyz, vel, width)
        self._in_flight.append((t + self._rng.uniform(0.0, self.jitter_s), target))
        self._deliver()

    def _deliver(self) -> None:
        """Hand over, in order, what has arrived by now; stamped with its arrival time."""
        t = self.sim.t
        while self._in_flight and self._in_flight[0][0] <= t + 1e-12:
            t_arrive, target = self._in_flight.pop(0)
            self.sim.submit(target, t_arrive)

    def move(
        self,
        goal: np.ndarray,
        duration_s: float,
        quat_wxyz: np.ndarray,
        gripper_width: float = float("nan"),
        settle_s: float = 0.0,
        stop_after_s: float | None = None,
        record: bool = True,
    ) -> Trace | None:
        """Minimum-jerk from the current reference to goal; targets stop at stop_after_s
        (the deadman then acts) or continue at the goal for settle_s."""
        sim = self.sim
        start = sim.x_ref.copy()
        goal = np.asarray(goal, dtype=float)
        t0 = sim.t
        n = round((duration_s + settle_s) / sim.dt)
        t_stop = duration_s + settle_s if stop_after_s is None else stop_after_s
        next_send = 0.0
        rows = [] if record else None
        for _ in range(n):
            s = sim.t - t0
            if s >= next_send - 1e-9 and s <= t_stop + 1e-9:
                p, v, _ = minimum_jerk(np.array([s]), start, goal, duration_s)
                self.send(p[0], v[0], quat_wxyz, gripper_width)
                gripper_width = float("nan")
                next_send += self.period_s
            sim.step(1)
            self._deliver()
            if rows is not None:
                rows.append(
                    (
                        sim.t_ctrl,
                        sim.x_ref.copy(),
                        sim.x_tcp.copy(),
                        sim.tau.copy(),
                        sim.d.qpos[sim.idx.arm_qpos].copy(),
                        sim.gripper_width(),
                    )
                )
        if rows is None:
            return None
        t = np.array([r[0] for r in rows])
        path, _, _ = minimum_jerk(t - t0, start, goal, duration_s)
        return Trace(
            t=t,
            path=path,
            x_ref=np.array([r[1] for r in rows]),
            x_tcp=np.array([r[2] for r in rows]),
            tau=np.array([r[3] for r in rows]),
            q=np.array([r[4] for r in rows]),
            gripper_width=np.array([r[5] for r in rows]),
        )
