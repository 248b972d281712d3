"""`execute --motion` (shell over a pure plan): a motion skill on the simulated Panda.

The arm goes from where it is to the motion's start along a minimum-jerk line slow enough for
`[robot] max_speed_mps` and `max_accel_mps2` (halved: the approach is not demonstrated), runs
the skill's rollout from the start to the goal, and holds the goal. A goal farther than the
demonstrations' scales the speeds up with the shape; the rollout is then slowed (a DMP's
duration scales its speed by 1/τ and its acceleration by 1/τ²) until its peaks are within
`MOTION_LIMIT_FRACTION` of the limits, so the sim's reference limiter never has to cut it.
The robot connection and the files are `execution.run`'s: robot.csv, summary.json, run.rrd
(the execute layout: the arm, its torques, tracking error, gripper and the status).

Paced (over Zenoh), the targets are streamed on the robot's clock, not the sender's: each
state the robot reports (its time τ) releases the targets due by τ plus the round trip measured
on the robot's clock, each stamped with its plan time. The sim (like a real arm's interpolator)
reaches a target when it arrives, so feeding the known delay forward makes it reach p(t) at
robot time t; a sim starved of CPU slows the robot clock, and the plan waits for it instead of
running away (on a loaded machine the wall-paced stream tracked at 26-78 mm RMS, DECISIONS.md).
robot.csv pairs each target with the TCP the robot reported for that same time (interpolated
between its states), so the tracking error is the commanded path at t against the TCP at t.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.errors import InputError
from lfd_daemon.execution.plan import Plan, PlanConfig, resample_rollout
from lfd_daemon.execution.run import EXECUTE_FILES, ROBOT_HEADER, plan_targets, robot_run
from lfd_daemon.files import atomic_write_json, staged_dir
from lfd_daemon.logging_rerun.robot import RobotLog, state_sample
from lfd_daemon.logging_rerun.status import RobotStatus, SessionStatus, StatusLog
from lfd_daemon.messages import Target
from lfd_daemon.skills.skill import Rollout, Skill
from lfd_daemon.synth.path import min_jerk

if TYPE_CHECKING:
    from lfd_daemon.transport.link import RobotLink

HOLD_S = 0.5
APPROACH_LIMIT_FRACTION = 0.5  # of the robot's speed and acceleration limits
MIN_APPROACH_S = 0.5
MOTION_LIMIT_FRACTION = 0.9
STATE_TIMEOUT_S = 1.0  # no new state this long: the robot is gone
_PLAN = PlanConfig()


def approach_duration(distance_m: float, max_speed: float, max_accel: float) -> float:
    """The shortest minimum-jerk duration over `distance_m` within the limits (its peak
    speed is 1.875 d/T, its peak acceleration 5.774 d/T²)."""
    return max(MIN_APPROACH_S, 1.875 * distance_m / max_speed,
               float(np.sqrt(5.774 * distance_m / max_accel)))


def within_limits(skill: Skill, start: np.ndarray, goal: np.ndarray, max_speed: float,
                  max_accel: float) -> Rollout:
    """The rollout at the demonstrations' duration, or slowed just enough for the limits."""
    ro = skill.rollout(start, goal)
    v = float(np.linalg.norm(ro.vel, axis=1).max())
    a = float(np.linalg.norm(np.gradient(ro.vel, ro.t_s, axis=0), axis=1).max())
    k = max(v / max_speed, np.sqrt(a / max_accel))
    if k <= 1.0:
        return ro
    return skill.rollout(start, goal, skill.defaults()[0] * k)


def plan_motion(skill: Skill, at: np.ndarray, start: np.ndarray, goal: np.ndarray,
                max_speed: float, max_accel: float, cfg: PlanConfig = _PLAN) -> Plan:
    """approach (at → start) at half the limits, motion (the rollout start → goal) within
    `MOTION_LIMIT_FRACTION` of them, hold (at the goal)."""
    at, start, goal = (np.asarray(p, float) for p in (at, start, goal))
    T = approach_duration(float(np.linalg.norm(start - at)),
                          APPROACH_LIMIT_FRACTION * max_speed, APPROACH_LIMIT_FRACTION * max_accel)
    n = int(np.ceil(T * cfg.rate_hz - 1e-9))  # on the target grid, ending at the start
    T = n / cfg.rate_hz
    t = np.arange(n + 1) / cfg.rate_hz
    s = min_jerk(t / T)
    ds = np.gradient(s, t) if t.size > 1 else np.zeros_like(t)
    pieces = [("approach", t, at + s[:, None] * (start - at), ds[:, None] * (start - at))]
    ro = within_limits(skill, start, goal, MOTION_LIMIT_FRACTION * max_speed,
                       MOTION_LIMIT_FRACTION * max_accel)
    pieces.append(("motion", *resample_rollout(ro.t_s, ro.pos, ro.vel, cfg.rate_hz)))
    th = np.arange(0.0, HOLD_S + 1e-9, 1.0 / cfg.rate_hz)
    pieces.append(("hold", th, np.tile(ro.pos[-1], (th.size, 1)), np.zeros((th.size, 3))))
    ts, ps, vs, labels = [], [], [], []
    t0 = 0.0
    for label, tt, p, v in pieces:
        if ts:  # each piece starts where the last ended
            tt, p, v = tt[1:], p[1:], v[1:]
        ts.append(t0 + tt)
        ps.append(p)
        vs.append(v)
        labels.append(np.full(tt.size, label, dtype=object))
        t0 = float(ts[-1][-1])
    n = sum(x.size for x in ts)
    return Plan(np.concatenate(ts), np.vstack(ps), np.vstack(vs), np.full(n, cfg.open_width_m),
                np.concatenate(labels))


def due(t_plan: np.ndarray, tau_s: float, lead_s: float) -> int:
    """How many of the (sorted) plan times are due at robot plan time `tau_s`: those the
    robot should reach before a target sent now arrives."""
    return int(np.searchsorted(t_plan, tau_s + lead_s, side="right"))


def at_times(t_s: np.ndarray, t_samples: np.ndarray, values: np.ndarray) -> np.ndarray:
    """`values` (n, k) sampled at the increasing `t_samples`, linearly interpolated at `t_s`
    (held beyond the ends)."""
    return np.stack([np.interp(t_s, t_samples, values[:, j]) for j in range(values.shape[1])], 1)


@dataclasses.dataclass(frozen=True)
class Streamed:
    """What the robot reported while a stream ran, its time counted from the plan's start."""

    t_s: np.ndarray  # (n,) robot time − plan start
    ee: np.ndarray  # (n, 3)
    gripper_width_m: np.ndarray  # (n,)
    tau: np.ndarray  # (n, 7)
    lead_s: float  # the round trip fed forward at the end


def stream_on_robot_clock(link: RobotLink, targets: list[tuple[float, Target, str]],
                          warmup_s: float, view: RobotLog | None = None) -> Streamed:
    """Send `targets` (plan time, target, phase) as the robot's reported time reaches them
    less the round trip, then follow the robot to the last plan time.

    The round trip is the robot time from the state that released a target to the state
    that echoes it (the sim echoes on arrival), least seen while the targets up to `warmup_s`
    (the approach, which ends at rest, so the change of lead is no jump) go out undelayed; then
    it is fixed: the robot's interpolator places every target by the earliest arrival seen, so
    a lead that shrank later would leave the path early. `view` gets every state seen, with
    the commanded path at its time."""
    t_plan = np.array([t for t, _, _ in targets])
    path = np.array([x.position for _, x, _ in targets])
    state, _ = link.latest()
    origin = state.t  # robot time of plan time 0
    stamp0 = time.monotonic()  # t_sent = stamp0 + plan time: a steady sender clock
    lead, rtt, sent, pending = 0.0, np.inf, 0, []  # pending: (seq, robot time it was released)
    ts, ee, width, tau = [], [], [], []
    while True:
        tau_s = state.t - origin
        ts.append(tau_s)
        ee.append(state.ee_position)
        width.append(state.gripper_width)
        tau.append(state.tau)
        if view is not None:
            view.add(state_sample(state, tau_s, at_times(np.array([tau_s]), t_plan, path)[0]))
        while pending and state.last_seq >= pending[0][0]:
            rtt = min(rtt, state.t - pending.pop(0)[1])
        if tau_s >= t_plan[-1]:
            break
        if tau_s >= warmup_s and lead == 0.0 and np.isfinite(rtt):
            lead, pending = rtt, []
        n = due(t_plan, tau_s, lead)
        for i in range(sent, n):
            t, target, _ = targets[i]
            link.send(dataclasses.replace(target, t_sent=stamp0 + t))
            link.check_followed()
            if lead == 0.0:
                pending.append((target.seq, state.t))
        sent = max(sent, n)
        last = state.t
        state, _ = link.wait_for(lambda s, last=last: s.t > last, STATE_TIMEOUT_S)
    return Streamed(np.array(ts), np.array(ee), np.array(width), np.array(tau), lead)


def execute_motion(cfg: Config, skill: Skill, start: np.ndarray, goal: np.ndarray, out: Path,
                   *, fast: bool = False, robot: str | None = None,
                   config_path: str | None = None) -> dict:
    """Run it; the summary has the motion's tracking RMS, the end error and the peak torque
    against the model's limits."""
    r = cfg.robot
    lo, hi = np.asarray(r.workspace_min_m), np.asarray(r.workspace_max_m)
    for name, p in (("--start", start), ("--goal", goal)):
        if np.any(p < lo) or np.any(p > hi):
            raise InputError(f"{name} {p.tolist()} is outside the robot's workspace "
                             f"{lo.tolist()} .. {hi.tolist()} (robot.workspace_min_m/max_m)")
    with staged_dir(out, EXECUTE_FILES) as work:  # a failed execution leaves `out` as it was
        return _execute_motion(cfg, skill, start, goal, work, fast=fast, robot=robot,
                               config_path=config_path)


def _execute_motion(cfg: Config, skill: Skill, start: np.ndarray, goal: np.ndarray, out: Path,
                    *, fast: bool, robot: str | None, config_path: str | None) -> dict:
    from lfd_daemon.robot.model import index_model, load_model

    r = cfg.robot
    tau_max = index_model(load_model()).tau_max
    quat = np.asarray(r.gripper_down_quat_wxyz, dtype=float)
    run = robot_run(cfg, out, fast=fast, robot=robot, config_path=config_path)
    with run as (bot, rec, view):  # the arm, target and tracking error drawn
        status = StatusLog(rec, SessionStatus("execute"))
        at = bot.reset(np.asarray(r.object_pos_m, float))
        plan = plan_motion(skill, at, start, goal, r.max_speed_mps, r.max_accel_mps2)
        targets = plan_targets(plan, quat, 0.0)
        t = np.array([x[0] for x in targets])
        lead_s = None
        if fast:
            states = [bot.send(target, tt) for tt, target, _ in targets]
            ee = np.array([s.ee_position for s in states])
            width = np.array([s.gripper_width for s in states])
            tau = np.array([s.tau for s in states])
        else:
            got = stream_on_robot_clock(bot.link, targets,
                                        float(plan.t[plan.phase == "approach"][-1]), view)
            ee = at_times(t, got.t_s, got.ee)
            width = at_times(t, got.t_s, got.gripper_width_m[:, None])[:, 0]
            tau = got.tau
            lead_s = got.lead_s
        tau_ratio = float(np.max(np.abs(tau) / tau_max))
        for i, (tt, target, phase) in enumerate(targets):  # the stream never stops: no hold
            status.set(tt, phase=phase, drops=view.dropped, robot=RobotStatus(
                armed=True, holding=False, following=True, gripper_width_m=float(width[i]),
                tracking_error_m=float(np.linalg.norm(target.position - ee[i]))))
    rows = [[tt, *target.position, *ee[i], width[i], phase]
            for i, (tt, target, phase) in enumerate(targets)]
    with open(out / "robot.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(ROBOT_HEADER)
        for row in rows:
            w.writerow([repr(float(v)) for v in row[:8]] + [row[8]])
    arr = np.array([row[1:7] for row in rows], float)
    motion = np.array([row[8] == "motion" for row in rows])
    err = np.linalg.norm(arr[:, :3] - arr[:, 3:], axis=1)
    summary = {
        "motion": skill.name, "demonstrations": skill.count, "start": start.tolist(),
        "goal": goal.tolist(), "fast": fast, "duration_s": rows[-1][0],
        "motion_duration_s": float(np.ptp(plan.t[plan.phase == "motion"])),
        "tracking_error_rms_m": float(np.sqrt(np.mean(err[motion] ** 2))),
        "tracking_error_max_m": float(err[motion].max()),
        "end_error_m": float(np.linalg.norm(arr[-1, 3:] - goal)),
        "peak_torque_fraction": tau_ratio,
        "lead_s": lead_s,  # the round trip fed forward (paced only)
    }
    atomic_write_json(out / "summary.json", summary)
    return summary
