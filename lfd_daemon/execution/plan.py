"""The learned task as one robot path (pure): reach → grasp → move → position → release.

Each DMP skill is rolled out from where the previous one ended (position and velocity). The
move skill's goal and goal velocity are carried from the demonstration's pick→place frame
onto the new pick→place (DESIGN.md, Skills: rotated and scaled), averaged over the
demonstrations that have both a move and a position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.skills import TaskModel, canonical_frame


@dataclass(frozen=True)
class PlanConfig:
    rate_hz: float = 100.0  # target stream rate
    grasp_s: float = 0.8  # hold at the pick point while the gripper closes
    release_s: float = 0.8  # hold at the place point while it opens
    open_width_m: float = 0.08
    closed_width_m: float = 0.0  # the fingers stop on the object


@dataclass(frozen=True, eq=False)
class Plan:
    """Targets at `rate_hz`: time from 0, position and velocity in W, gripper width, phase."""

    t: np.ndarray  # (n,)
    pos: np.ndarray  # (n, 3)
    vel: np.ndarray  # (n, 3)
    width: np.ndarray  # (n,)
    phase: np.ndarray  # (n,) labels


def move_goal(task: TaskModel, pick: np.ndarray, place: np.ndarray) -> tuple[np.ndarray, ...]:
    """The move skill's goal and goal velocity for a new pick→place."""
    move, position = task.skills["move"], task.skills["position"]
    places = {r.demo: r.goal for r in position.records}
    goals, vels = [], []
    for r in move.records:
        demo_place = places.get(r.demo, r.goal)  # no position learned: the move ends there
        frame = canonical_frame(r.start, demo_place)
        goals.append(frame.point_to(r.goal))
        vels.append(frame.vector_to(r.goal_velocity))
    new = canonical_frame(pick, place)
    return new.point_from(np.mean(goals, axis=0)), new.vector_from(np.mean(vels, axis=0))


def _sample(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, rate_hz: float) -> tuple:
    """Resample a 1 kHz rollout onto the target rate, keeping its last sample."""
    grid = np.arange(0.0, t[-1], 1.0 / rate_hz)
    grid = np.append(grid, t[-1]) if grid.size == 0 or grid[-1] < t[-1] - 1e-9 else grid
    cols = [np.interp(grid, t, a[:, d]) for a in (pos, vel) for d in range(3)]
    return grid, np.column_stack(cols[:3]), np.column_stack(cols[3:])


def plan_task(task: TaskModel, start: np.ndarray, pick: np.ndarray, place: np.ndarray,
              cfg: PlanConfig = PlanConfig()) -> Plan:
    """The whole reproduction from the robot's current position `start` (at rest)."""
    for name in ("reach", "move", "position"):
        if not task.skills[name].count:
            raise InputError(f"the skills file has no learned {name!r} skill; demonstrate the "
                             "task (grasp and release spoken) and run process again")
    start, pick, place = (np.asarray(p, dtype=float) for p in (start, pick, place))
    pieces: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float]] = []
    zero = np.zeros(3)

    def hold(label: str, at: np.ndarray, duration: float, width: float) -> None:
        t = np.arange(0.0, duration + 1e-9, 1.0 / cfg.rate_hz)
        pieces.append((label, t, np.tile(at, (t.size, 1)), np.zeros((t.size, 3)), width))

    def skill(label: str, s: np.ndarray, v0: np.ndarray, goal: np.ndarray, width: float,
              gv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        ro = task.skills[label].rollout(s, goal, start_velocity=v0, goal_velocity=gv)
        pieces.append((label, *_sample(ro.t_s, ro.pos, ro.vel, cfg.rate_hz), width))
        return ro.pos[-1], ro.vel[-1]

    skill("reach", start, zero, pick, cfg.open_width_m)
    hold("grasp", pick, cfg.grasp_s, cfg.closed_width_m)
    g, gv = move_goal(task, pick, place)
    end, v_end = skill("move", pick, zero, g, cfg.closed_width_m, gv)
    skill("position", end, v_end, place, cfg.closed_width_m)
    hold("release", place, cfg.release_s, cfg.open_width_m)

    ts, ps, vs, ws, labels = [], [], [], [], []
    t0 = 0.0
    for label, t, p, v, w in pieces:
        if ts:  # each piece starts where the last ended: drop its duplicate first sample
            t, p, v = t[1:], p[1:], v[1:]
            if t.size == 0:
                continue
        ts.append(t0 + t)
        ps.append(p)
        vs.append(v)
        ws.append(np.full(t.size, w))
        labels.append(np.full(t.size, label, dtype=object))
        t0 = float(ts[-1][-1])
    return Plan(np.concatenate(ts), np.vstack(ps), np.vstack(vs), np.concatenate(ws),
                np.concatenate(labels))
