"""`lfd-daemon execute`: reproduce the learned task on the simulated Panda at a new pick and
place (robot base frame W, metres; an optional yaw in degrees about base z: the box lies so at
the pick and is set down so at the place), or with --motion NAME a motion skill (`motion
learn`) from --start to --goal."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lfd_daemon.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("execute", help="reproduce the learned task on the simulated Panda",
                       description=__doc__)
    p.add_argument("skills", type=Path, help="skills.json written by process or run; with "
                                             "--motion the file of `motion learn`")
    p.add_argument("--pick", metavar="X,Y,Z[,YAW_DEG]",
                   help="pick point in W (m) and the box's yaw there (degrees, default 0)")
    p.add_argument("--place", metavar="X,Y,Z[,YAW_DEG]",
                   help="place point in W (m) and the box's yaw there (degrees; default: "
                        "the pick yaw turned as the demonstrations turned)")
    p.add_argument("--motion", metavar="NAME", help="run the motion skill NAME instead")
    p.add_argument("--start", metavar="X,Y,Z", help="--motion: its start in W (m)")
    p.add_argument("--goal", metavar="X,Y,Z", help="--motion: its goal in W (m)")
    p.add_argument("--out", required=True, type=Path, help="directory for robot.csv, summary")
    p.add_argument("--fast", action="store_true", help="step an in-process sim, unpaced")
    p.add_argument("--robot", metavar="NAME", help="robot name in the Zenoh keys")
    p.add_argument("--config", help="TOML file merged over configs/default.toml")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.commands.rollout import parse_pose
    from lfd_daemon.config import load_config
    from lfd_daemon.execution.run import execute

    if args.motion is not None:
        return _motion(args)
    if args.pick is None or args.place is None or args.start or args.goal:
        raise InputError("execute wants --pick and --place (or --motion NAME with --start "
                         "and --goal)")
    cfg = load_config(args.config)
    (pick, pick_yaw), (place, place_yaw) = parse_pose("pick", args.pick), parse_pose(
        "place", args.place)
    s = execute(cfg, args.skills, np.array(pick), np.array(place), args.out, fast=args.fast,
                robot=args.robot, config_path=args.config, pick_yaw_deg=pick_yaw or 0.0,
                place_yaw_deg=place_yaw)
    yaw = ("" if s.object_yaw_error_deg is None
           else f" and {s.object_yaw_error_deg:.1f}° from the place yaw")
    print(f"gripper closed {_mm(s.close_error_m)} from the pick point, opened "
          f"{_mm(s.open_error_m)} from the place point; object "
          f"{_mm(s.object_error_m)} from the place point{yaw} → {args.out}")
    return 0


def _motion(args: argparse.Namespace) -> int:
    import json

    from lfd_daemon.commands.rollout import parse_xyz
    from lfd_daemon.config import load_config
    from lfd_daemon.execution.motion import execute_motion
    from lfd_daemon.skills.motion import from_dict

    if args.start is None or args.goal is None or args.pick or args.place:
        raise InputError("execute --motion wants --start and --goal (not --pick, --place)")
    start, goal = np.array(parse_xyz("start", args.start)), np.array(parse_xyz("goal", args.goal))
    cfg = load_config(args.config)
    try:
        data = json.loads(args.skills.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read motion skills file {args.skills}: {e}") from None
    skills = from_dict(data, str(args.skills))
    if args.motion not in skills:
        raise InputError(f"no motion {args.motion!r} in {args.skills}: it has "
                         f"{', '.join(sorted(skills)) or 'none'}")
    s = execute_motion(cfg, skills[args.motion], start, goal, args.out, fast=args.fast,
                       robot=args.robot, config_path=args.config)
    print(f"motion {args.motion!r}: tracking RMS {s['tracking_error_rms_m'] * 1e3:.1f} mm, "
          f"ended {s['end_error_m'] * 1e3:.1f} mm from the goal, peak torque "
          f"{100 * s['peak_torque_fraction']:.0f} % of the limit → {args.out}")
    return 0


def _mm(v: float | None) -> str:
    return "never" if v is None else f"{v * 1e3:.1f} mm"
