"""`lfd-daemon execute`: reproduce the learned task on the simulated Panda at a new pick and
place (robot base frame W, metres)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("execute", help="reproduce the learned task on the simulated Panda",
                       description=__doc__)
    p.add_argument("skills", type=Path, help="skills.json written by process or run")
    p.add_argument("--pick", required=True, metavar="X,Y,Z", help="pick point in W (m)")
    p.add_argument("--place", required=True, metavar="X,Y,Z", help="place point in W (m)")
    p.add_argument("--out", required=True, type=Path, help="directory for robot.csv, summary")
    p.add_argument("--fast", action="store_true", help="step an in-process sim, unpaced")
    p.add_argument("--robot", metavar="NAME", help="robot name in the Zenoh keys")
    p.add_argument("--config", help="TOML file merged over configs/default.toml")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.execution.run import execute

    cfg = load_config(args.config)
    from lfd_daemon.commands.rollout import parse_xyz

    pick, place = np.array(parse_xyz("pick", args.pick)), np.array(parse_xyz("place", args.place))
    s = execute(cfg, args.skills, pick, place, args.out, fast=args.fast, robot=args.robot,
                config_path=args.config)
    print(f"gripper closed {_mm(s.close_error_m)} from the pick point, opened "
          f"{_mm(s.open_error_m)} from the place point; object "
          f"{_mm(s.object_error_m)} from the place point → {args.out}")
    return 0


def _mm(v: float | None) -> str:
    return "never" if v is None else f"{v * 1e3:.1f} mm"
