"""The learned task as one robot path (pure): reach → grasp → move → position → release.

Each DMP skill is rolled out from where the previous one ended (position and velocity). The
move skill's goal and goal velocity are carried from the demonstration's pick→place frame
onto the new pick→place (DESIGN.md, Skills: rotated and scaled), averaged over the
demonstrations that have both a move and a position.

Orientation: the gripper points down and turns about the vertical only (its tilt stays 0,
within any tilt limit). Its yaw at the pick is the pick yaw, at the place the place yaw, each
mod 180° (the gripper's fingers are symmetric; the nearer turn is taken); without a place yaw
it is the pick yaw plus the demonstrations' mean turn from grasp to release, so the learned
change is carried relative to the new pick yaw. Between, each skill's quaternion DMP shapes
the turn (its yaw part), and a skill whose turn would be faster than `max_angular_speed_radps`
is slowed down, position and orientation together (one canonical system). Grasp and release
keep the orientation the gripper has there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.skills import TaskModel, canonical_frame
from lfd_daemon.skills.orientation import with_yaw, yaw


@dataclass(frozen=True)
class PlanConfig:
    rate_hz: float = 100.0  # target stream rate
    grasp_s: float = 0.8  # hold at the pick point while the gripper closes
    release_s: float = 0.8  # hold at the place point while it opens
    open_width_m: float = 0.08
    closed_width_m: float = 0.0  # the fingers stop on the object
    max_angular_speed_radps: float = 0.8  # the sim's limit (1 rad/s by default) with margin


@dataclass(frozen=True, eq=False)
class Plan:
    """Targets at `rate_hz`: time from 0, position and velocity in W, gripper width, phase."""

    t: np.ndarray  # (n,)
    pos: np.ndarray  # (n, 3)
    vel: np.ndarray  # (n, 3)
    width: np.ndarray  # (n,)
    phase: np.ndarray  # (n,) labels
    yaw: np.ndarray | None = None  # (n,) rad, the gripper's turn about base z; None: 0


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


def resample_rollout(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, rate_hz: float) -> tuple:
    """Resample a 1 kHz rollout onto the target rate, keeping its last sample."""
    grid = np.arange(0.0, t[-1], 1.0 / rate_hz)
    grid = np.append(grid, t[-1]) if grid.size == 0 or grid[-1] < t[-1] - 1e-9 else grid
    cols = [np.interp(grid, t, a[:, d]) for a in (pos, vel) for d in range(3)]
    return grid, np.column_stack(cols[:3]), np.column_stack(cols[3:])


def nearest_turn(yaw_rad: float, near_rad: float) -> float:
    """yaw_rad + k·π nearest to near_rad: the same grasp for a two-finger gripper."""
    return near_rad + math.remainder(yaw_rad - near_rad, math.pi)


def place_yaw(task: TaskModel, pick_yaw_rad: float, place_yaw_rad: float | None) -> float:
    """The gripper's yaw at the place, from its yaw at the pick: the learned turn from grasp
    to release (move and position), or the given place yaw mod π nearest to it."""
    turned = pick_yaw_rad + task.skills["move"].yaw_change() + task.skills[
        "position"].yaw_change()
    return turned if place_yaw_rad is None else nearest_turn(place_yaw_rad, turned)


def plan_task(task: TaskModel, start: np.ndarray, pick: np.ndarray, place: np.ndarray,
              cfg: PlanConfig = PlanConfig(), start_yaw_rad: float = 0.0,
              pick_yaw_rad: float = 0.0, place_yaw_rad: float | None = None) -> Plan:
    """The whole reproduction from the robot's current position `start` (at rest) and yaw
    `start_yaw_rad`; yaws about base z, relative to the gripper pointing down."""
    for name in ("reach", "move", "position"):
        if not task.skills[name].count:
            raise InputError(f"the skills file has no learned {name!r} skill; demonstrate the "
                             "task (grasp and release spoken) and run process again")
    start, pick, place = (np.asarray(p, dtype=float) for p in (start, pick, place))
    pieces: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]] = []
    zero = np.zeros(3)

    def hold(label: str, at: np.ndarray, duration: float, width: float, psi: float) -> None:
        t = np.arange(0.0, duration + 1e-9, 1.0 / cfg.rate_hz)
        pieces.append((label, t, np.tile(at, (t.size, 1)), np.zeros((t.size, 3)), width,
                       np.full(t.size, psi)))

    def skill(label: str, s: np.ndarray, v0: np.ndarray, goal: np.ndarray, width: float,
              psi: tuple[float, float], gv: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, float]:
        sk = task.skills[label]
        tau = sk.defaults()[0]
        for _ in range(2):  # once more, slowed down, if the turn is too fast
            ro = sk.rollout(s, goal, tau, v0, gv, with_yaw(psi[0]), with_yaw(psi[1]))
            assert ro.quat is not None
            turn = psi[0] + np.unwrap(np.remainder(yaw(ro.quat) - psi[0] + np.pi, 2 * np.pi)
                                      - np.pi)
            peak = float(np.abs(np.gradient(turn, ro.t_s)).max()) if turn.size > 1 else 0.0
            if peak <= cfg.max_angular_speed_radps:
                break
            tau *= peak / cfg.max_angular_speed_radps * 1.02
        t, p, v = resample_rollout(ro.t_s, ro.pos, ro.vel, cfg.rate_hz)
        pieces.append((label, t, p, v, width, np.interp(t, ro.t_s, turn)))
        return ro.pos[-1], ro.vel[-1], float(turn[-1])

    psi_pick = nearest_turn(pick_yaw_rad, start_yaw_rad)
    psi_place = place_yaw(task, psi_pick, place_yaw_rad)
    psi_move = psi_place - task.skills["position"].yaw_change()
    skill("reach", start, zero, pick, cfg.open_width_m, (start_yaw_rad, psi_pick))
    hold("grasp", pick, cfg.grasp_s, cfg.closed_width_m, psi_pick)
    g, gv = move_goal(task, pick, place)
    end, v_end, psi_end = skill("move", pick, zero, g, cfg.closed_width_m, (psi_pick, psi_move),
                                gv)  # it ends at T, still turning: position goes on from there
    skill("position", end, v_end, place, cfg.closed_width_m, (psi_end, psi_place))
    hold("release", place, cfg.release_s, cfg.open_width_m, psi_place)

    ts, ps, vs, ws, labels, ys = [], [], [], [], [], []
    t0 = 0.0
    for label, t, p, v, w, y in pieces:
        if ts:  # each piece starts where the last ended: drop its duplicate first sample
            t, p, v, y = t[1:], p[1:], v[1:], y[1:]
            if t.size == 0:
                continue
        ts.append(t0 + t)
        ps.append(p)
        vs.append(v)
        ws.append(np.full(t.size, w))
        labels.append(np.full(t.size, label, dtype=object))
        ys.append(y)
        t0 = float(ts[-1][-1])
    return Plan(np.concatenate(ts), np.vstack(ps), np.vstack(vs), np.concatenate(ws),
                np.concatenate(labels), np.concatenate(ys))
