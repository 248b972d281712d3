"""`lfd-daemon rollout`: roll one learned skill out in W to a CSV (t,x,y,z,vx,vy,vz, then its
orientation qw,qx,qy,qz and angular velocity wx,wy,wz as in trajectory.csv)."""

from __future__ import annotations

import argparse
import io
import math
from pathlib import Path

from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write

CSV_HEADER = "t,x,y,z,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rollout", help="roll a learned skill out to new start/goal (base frame)",
        epilog="Write a vector with a leading minus as --start=-0.1,0.2,0.3. A yaw turns the "
               "gripper (pointing down) about base z; without --goal's, the skill's learned "
               "turn is carried on from the start yaw.")
    p.add_argument("skills", metavar="SKILLS", help="skills.json written by process or run")
    p.add_argument("--skill", required=True, help="reach, move or position")
    p.add_argument("--start", required=True, metavar="X,Y,Z[,YAW_DEG]",
                   help="start position (m, W) and yaw (degrees, default 0)")
    p.add_argument("--goal", required=True, metavar="X,Y,Z[,YAW_DEG]",
                   help="goal position (m, W) and yaw (degrees)")
    p.add_argument("--goal-velocity", metavar="VX,VY,VZ", help="final velocity (m/s), move only")
    p.add_argument("--duration", type=str, metavar="T", help="duration (s); default: the demos'")
    p.add_argument("--out", required=True, metavar="F.csv", help="output CSV")
    p.set_defaults(func=run)


MAX_POSITION_M = 10.0  # a position in the robot's base frame (also in skills.json)
MAX_SPEED_MPS = 10.0


def parse_xyz(name: str, text: str, limit: float = MAX_POSITION_M,
              unit: str = "m") -> tuple[float, float, float]:
    """`--NAME X,Y,Z` as three finite numbers within ±limit (also used by `execute`)."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"--{name} {text!r}: expected three numbers X,Y,Z") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(f"--{name} {text!r}: expected three finite numbers X,Y,Z")
    if max(abs(x) for x in v) > limit:
        raise InputError(f"--{name} {text!r}: each of X,Y,Z must be in "
                         f"[-{limit:g}, {limit:g}] {unit}")
    return v  # type: ignore[return-value]


MAX_YAW_DEG = 360.0


def parse_pose(name: str, text: str) -> tuple[tuple[float, float, float], float | None]:
    """`--NAME X,Y,Z[,YAW_DEG]`: a position as `parse_xyz` and an optional yaw in degrees
    (finite, within ±360) about base z."""
    if text.count(",") > 3:
        raise InputError(f"--{name} {text!r}: expected X,Y,Z[,YAW_DEG]")
    if text.count(",") < 3:
        return parse_xyz(name, text), None
    head, _, tail = text.rpartition(",")
    xyz = parse_xyz(name, head)
    try:
        yaw = float(tail)
    except ValueError:
        raise InputError(f"--{name} {text!r}: expected X,Y,Z[,YAW_DEG], the yaw in degrees"
                         ) from None
    if not (math.isfinite(yaw) and abs(yaw) <= MAX_YAW_DEG):
        raise InputError(f"--{name} {text!r}: the yaw must be a finite angle in "
                         f"[-{MAX_YAW_DEG:g}, {MAX_YAW_DEG:g}] degrees")
    return xyz, yaw


MAX_DURATION_S = 60.0  # a 1 kHz rollout of this holds 60,000 samples; a motion is seconds long


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from lfd_daemon.skills import DMP_SKILLS, load_task
    from lfd_daemon.skills.orientation import with_yaw

    start, start_yaw = parse_pose("start", args.start)
    goal, goal_yaw = parse_pose("goal", args.goal)
    goal_velocity = None if args.goal_velocity is None else parse_xyz(
        "goal-velocity", args.goal_velocity, MAX_SPEED_MPS, "m/s")
    duration = None
    if args.duration is not None:
        try:
            duration = float(args.duration)
        except ValueError:
            raise InputError(f"--duration {args.duration!r}: expected seconds") from None
        if not (math.isfinite(duration) and 0.0 < duration <= MAX_DURATION_S):
            raise InputError(f"--duration {args.duration!r}: expected a duration in "
                             f"(0, {MAX_DURATION_S:g}] s")
    if args.skill not in DMP_SKILLS:
        raise InputError(f"--skill {args.skill!r}: valid are {', '.join(DMP_SKILLS)}")
    out = Path(args.out)
    if not out.parent.is_dir() or out.is_dir():
        raise InputError(f"--out {out}: not a file in an existing directory")
    task = load_task(args.skills)
    skill = task.skills[args.skill]
    yaw0 = math.radians(start_yaw or 0.0)
    yaw1 = yaw0 + skill.yaw_change() if goal_yaw is None else math.radians(goal_yaw)
    ro = skill.rollout(start, goal, duration, None, goal_velocity, with_yaw(yaw0),
                       with_yaw(yaw1))
    rows = np.column_stack([ro.t_s, ro.pos, ro.vel, ro.quat, ro.angvel])
    if not np.all(np.isfinite(rows)):  # never a CSV of NaN with exit 0
        raise InputError(f"rollout of {args.skill!r} from {args.skills} is not finite; "
                         "nothing written")
    buf = io.BytesIO()
    np.savetxt(buf, rows, delimiter=",",
               header=CSV_HEADER, comments="", fmt="%.17g")
    atomic_write(out, lambda f: f.write(buf.getvalue()))
    return 0
