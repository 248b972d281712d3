"""`execute` (shell): the learned task reproduced on the simulated Panda.

Over Zenoh, paced to the wall clock, on a running sim (found by its liveliness token) or on
one started for the run; with `fast`, on a `PandaSim` stepped in lock-step in this process
(an unpaced sim over Zenoh would outrun the targets and trip its deadman; DECISIONS.md).
The object lies at the pick yaw; the gripper turns about the vertical as the plan says.
Writes `robot.csv`, `summary.json` and `run.rrd`.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import logging
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

import numpy as np
import rerun as rr

from lfd_daemon import quaternion as qt
from lfd_daemon.config import Config
from lfd_daemon.contracts import ExecuteSummary, to_json
from lfd_daemon.errors import DeviceError, InputError
from lfd_daemon.execution.plan import Plan, PlanConfig, place_yaw, plan_task
from lfd_daemon.files import atomic_write_json, staged_dir
from lfd_daemon.logging_rerun.logger import saved_recording
from lfd_daemon.logging_rerun.robot import RobotLog, log_camera, sim_sample, state_sample
from lfd_daemon.logging_rerun.status import RobotStatus, SessionStatus, StatusLog, skill_statuses
from lfd_daemon.messages import RobotState, Target, TargetKind
from lfd_daemon.robot.sim import OBJECT_HALF_SIZE_M
from lfd_daemon.skills import TaskModel, load_task
from lfd_daemon.skills.rerun_log import log_skills

log = logging.getLogger(__name__)
ROBOT_HEADER = ["t", "target_x", "target_y", "target_z", "ee_x", "ee_y", "ee_z",
                "gripper_width", "phase"]
SETTLE_S = 0.5  # hold at the end so the released object comes to rest
EXECUTE_FILES = ("run.rrd", "robot.csv", "summary.json")  # what an execution writes
IDLE_CHECK_S = 0.25  # above the deadman time (0.2 s): a live stream sends within it


class Robot(Protocol):
    """What `execute` needs of a robot: reset the scene, take a target, report a state; each
    feeds `view` (the Rerun robot log) with what it knows of the robot and the object."""

    view: RobotLog | None

    def reset(self, object_pos: np.ndarray, object_yaw_rad: float = 0.0) -> np.ndarray: ...
    def send(self, target: Target, t_plan: float) -> RobotState: ...
    def object_pose(self) -> np.ndarray: ...
    def close(self) -> None: ...


class InProcessRobot:
    def __init__(self, cfg: Config) -> None:
        from lfd_daemon.robot.sim import PandaSim

        self.sim = PandaSim(cfg.robot)
        self.t0 = 0.0
        self.view: RobotLog | None = None

    def reset(self, object_pos: np.ndarray, object_yaw_rad: float = 0.0) -> np.ndarray:
        self.sim.reset(object_pos=object_pos, object_yaw_rad=object_yaw_rad)
        self.t0 = self.sim.t
        return self.sim.state().ee_position

    def send(self, target: Target, t_plan: float) -> RobotState:
        sim = self.sim
        sim.submit(dataclasses.replace(target, t_sent=sim.t), sim.t)
        for _ in range(int(round((self.t0 + t_plan - sim.t) / sim.dt))):
            sim.step(1)
            if self.view is not None:  # every 1 kHz step, the true object pose included
                self.view.add(sim_sample(sim, sim.t - self.t0, target.position))
        return sim.state()

    def object_pose(self) -> np.ndarray:
        return self.sim.object_pose()

    def close(self) -> None:
        pass


class ZenohRobot:
    def __init__(self, cfg: Config, robot: str | None, config_path: str | None) -> None:
        from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
        from lfd_daemon.transport.keys import Keys
        from lfd_daemon.transport.link import RobotLink, wait_alive
        from lfd_daemon.transport.session import open_session, session_config

        zc = cfg.zenoh.for_robot(robot)
        self.keys = Keys(zc.prefix, zc.robot)
        self.proc: SimProcess | None = None
        self.session = open_session(session_config(zc, "node"))
        if not wait_alive(self.session, self.keys, "sim", 1.0):
            self.session.close()
            endpoint = free_tcp_endpoint()
            log.info("no running sim for robot %s; starting one on %s", zc.robot, endpoint)
            self.proc = SimProcess(listen=endpoint, robot=zc.robot, config=config_path)
            self.proc.start()
            zc = dataclasses.replace(zc, connect=(endpoint,))
            self.session = open_session(session_config(zc, "node"))
            if not wait_alive(self.session, self.keys, "sim", 10.0):
                self.close()
                raise DeviceError(f"the started sim on {endpoint} did not come up")
        self.link = RobotLink(self.session, self.keys)
        self.t0 = 0.0
        self.view: RobotLog | None = None
        self._object = np.zeros(7)  # the state carries no object pose: inferred (see send)
        self._carry: np.ndarray | None = None

    def reset(self, object_pos: np.ndarray, object_yaw_rad: float = 0.0) -> np.ndarray:
        self._check_idle()
        reply = self.link.command("reset", {"object": [float(v) for v in object_pos],
                                            "object_yaw_rad": float(object_yaw_rad)})
        self.link.wait_for(lambda s: s.last_seq == 0 or s.t < 1.0, 5.0)
        self.t0 = time.monotonic()
        self._object = np.r_[reply["object"], reply.get("object_quat", [1.0, 0.0, 0.0, 0.0])]
        self._carry = None
        return np.asarray(reply["ee_position"], dtype=float)

    def send(self, target: Target, t_plan: float) -> RobotState:
        wait = self.t0 + t_plan - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self.link.send(dataclasses.replace(target, t_sent=time.monotonic()))
        self.link.check_followed()
        state, _ = self.link.latest()
        if state is None:
            raise DeviceError(f"no state on {self.keys.state}")
        if self.view is not None:
            obj = self._carried(target, state)
            self.view.add(state_sample(state, t_plan, target.position, obj))
        return state

    def _check_idle(self) -> None:
        """DeviceError when the robot takes another daemon's targets now: a reset would move
        the arm under it, and ours would be dropped for its stream."""
        before, _ = self.link.wait_for(lambda _s: True, 5.0)
        self.link.check_followed()  # disarmed
        time.sleep(IDLE_CHECK_S)
        after, _ = self.link.latest()
        if after.accepted > before.accepted:
            raise DeviceError(
                f"robot {self.keys.robot} is following another stream of targets (id "
                f"{after.stream}; {after.accepted - before.accepted} accepted in "
                f"{IDLE_CHECK_S:g} s): another daemon drives it, so it is not reset")

    def _carried(self, target: Target, s: RobotState) -> np.ndarray:
        """The object for the view only: where the reset put it, then carried rigidly by the
        fingers while they are commanded shut and stopped on it, then left where let go."""
        closed_on_it = (target.gripper_width < 2 * OBJECT_HALF_SIZE_M
                        and s.gripper_width <= 2 * OBJECT_HALF_SIZE_M + 0.002)
        if closed_on_it and self._carry is None:
            self._carry = self._object[:3] - s.ee_position
        elif not closed_on_it:
            self._carry = None
        if self._carry is not None:
            self._object[:3] = s.ee_position + self._carry
        return self._object.copy()

    def object_pose(self) -> np.ndarray:
        """(7,) position and orientation; NaN orientation from a sim that reports none."""
        reply = self.link.command("hold", {})
        return np.asarray([*reply["object"], *reply.get("object_quat", [math.nan] * 4)],
                          dtype=float)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.link.close()
        with contextlib.suppress(Exception):
            self.session.close()
        if self.proc is not None:
            self.proc.stop()


def plan_targets(plan: Plan, quat: np.ndarray, settle_s: float) -> list[tuple[float, Target, str]]:
    """The plan as pose targets, then its last pose held for `settle_s` (still "release");
    `quat` is the gripper pointing down, turned about base z by the plan's yaw."""
    yaw = np.zeros(plan.t.size) if plan.yaw is None else plan.yaw
    quats = qt.mul(qt.exp(np.outer(yaw, [0.0, 0.0, 1.0])), quat)
    out = [(float(plan.t[i]), Target(i + 1, 0.0, TargetKind.POSE, plan.pos[i], quats[i],
                                     plan.vel[i], float(plan.width[i])), str(plan.phase[i]))
           for i in range(plan.t.size)]
    dt = float(plan.t[1] - plan.t[0]) if plan.t.size > 1 else 0.01
    t_end, last, phase = out[-1]
    for k in range(1, int(settle_s / dt) + 1):
        out.append((t_end + k * dt,
                    dataclasses.replace(last, seq=last.seq + k, velocity=np.zeros(3)), phase))
    return out


def object_yaw(quat_wxyz: np.ndarray) -> float:
    """The box's turn about the vertical (rad), from its orientation (NaN if unknown)."""
    return float(qt.swing_twist(quat_wxyz, np.array([0.0, 0.0, 1.0]))[0])


@contextlib.contextmanager
def robot_run(cfg: Config, out: Path, *, fast: bool, robot: str | None,
              config_path: str | None) -> Iterator[tuple[Robot, rr.RecordingStream, RobotLog]]:
    """One execution's robot (in this process, or the sim over Zenoh) and `out/run.rrd`, the
    arm drawn into it from the robot's states; the robot and the drawing are closed after the
    block, and the file checked whole when the block succeeded."""
    bot: Robot = InProcessRobot(cfg) if fast else ZenohRobot(cfg, robot, config_path)
    with saved_recording(out / "run.rrd", kind="execute") as rec:
        try:
            bot.view = view = RobotLog(rec).start()
            yield bot, rec, view
        finally:
            bot.close()
            if bot.view is not None:
                bot.view.close()


def execute(cfg: Config, skills: Path, pick: np.ndarray, place: np.ndarray, out: Path, *,
            fast: bool = False, robot: str | None = None, config_path: str | None = None,
            pick_yaw_deg: float = 0.0, place_yaw_deg: float | None = None) -> ExecuteSummary:
    """`config_path` is handed to a sim this starts, so both run on the same settings. The
    object lies at `pick_yaw_deg`; `place_yaw_deg` None: turned as the demonstrations did."""
    lo, hi = np.asarray(cfg.robot.workspace_min_m), np.asarray(cfg.robot.workspace_max_m)
    for name, p in (("--pick", pick), ("--place", place)):
        if np.any(p < lo) or np.any(p > hi):
            raise InputError(f"{name} {p.tolist()} is outside the robot's workspace "
                             f"{lo.tolist()} .. {hi.tolist()} (robot.workspace_min_m/max_m)")
    task = load_task(skills)
    with staged_dir(out, EXECUTE_FILES) as work:  # a failed execution leaves `out` as it was
        return _execute(cfg, task, skills, pick, place, work, fast=fast, robot=robot,
                        config_path=config_path, pick_yaw_deg=pick_yaw_deg,
                        place_yaw_deg=place_yaw_deg)


def _execute(cfg: Config, task: TaskModel, skills: Path, pick: np.ndarray, place: np.ndarray,
             out: Path, *, fast: bool, robot: str | None, config_path: str | None,
             pick_yaw_deg: float, place_yaw_deg: float | None) -> ExecuteSummary:
    quat = np.asarray(cfg.robot.gripper_down_quat_wxyz, dtype=float)
    run = robot_run(cfg, out, fast=fast, robot=robot, config_path=config_path)
    with run as (bot, rec, view):
        log_camera(rec, task.T_base_cam, cfg.camera)
        log_skills(rec, task)  # where the demonstrations were, beside the new execution
        status = StatusLog(rec, SessionStatus("execute", skills=skill_statuses(task)))
        rows: list[list] = []
        pick_rad = math.radians(pick_yaw_deg)
        place_rad = None if place_yaw_deg is None else math.radians(place_yaw_deg)
        start = bot.reset(pick, pick_rad)  # home: the gripper down at yaw 0
        plan_cfg = PlanConfig(max_angular_speed_radps=0.8 * cfg.robot.max_angular_speed_radps)
        plan = plan_task(task, start, pick, place, plan_cfg, 0.0, pick_rad, place_rad)
        close_at = open_at = None
        for i, (t, target, phase) in enumerate(plan_targets(plan, quat, SETTLE_S)):
            s = bot.send(target, t)
            rows.append([t, *target.position, *s.ee_position, s.gripper_width, phase])
            if phase == "grasp" and close_at is None:
                close_at = s.ee_position.copy()
            if phase == "release" and open_at is None:
                open_at = s.ee_position.copy()
            err = float(np.linalg.norm(target.position - s.ee_position))
            status.set(t, phase=phase, drops=s.dropped + view.dropped,
                       robot=RobotStatus(  # after the plan its last pose is held (settling)
                           armed=True, holding=i >= plan.t.size, following=i < plan.t.size,
                           deadman=False, gripper_width_m=s.gripper_width,
                           tracking_error_m=err))
        pose = bot.object_pose()
        obj = pose[:3]
    with open(out / "robot.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(ROBOT_HEADER)
        for r in rows:
            w.writerow([repr(float(v)) for v in r[:8]] + [r[8]])
    # the box's yaw at the place: the given one, or the pick's turned as the gripper turned
    want = place_rad if place_rad is not None else place_yaw(task, pick_rad, None)
    final_yaw = object_yaw(pose[3:]) if np.all(np.isfinite(pose[3:])) else None
    summary = ExecuteSummary(
        skills=str(skills), pick=pick.tolist(), place=place.tolist(), fast=fast,
        duration_s=rows[-1][0],
        gripper_close_position=None if close_at is None else close_at.tolist(),
        gripper_open_position=None if open_at is None else open_at.tolist(),
        close_error_m=None if close_at is None else float(np.linalg.norm(close_at - pick)),
        open_error_m=None if open_at is None else float(np.linalg.norm(open_at - place)),
        object_final_position=obj.tolist(),
        object_error_m=float(np.linalg.norm(obj - place)),
        tracking_error_rms_m=float(np.sqrt(np.mean(
            [np.sum((np.array(r[1:4]) - np.array(r[4:7])) ** 2) for r in rows]))),
        pick_yaw_deg=float(pick_yaw_deg), place_yaw_deg=math.degrees(want),
        object_final_yaw_deg=None if final_yaw is None else math.degrees(final_yaw),
        object_yaw_error_deg=None if final_yaw is None else abs(math.degrees(
            math.remainder(final_yaw - want, math.pi))),
    )
    atomic_write_json(out / "summary.json", to_json(summary))
    return summary
