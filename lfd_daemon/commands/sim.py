"""`lfd-daemon sim`: the headless MuJoCo Panda impedance loop, talking Zenoh.

Started on its own (a service, a terminal), it keeps a disarm (`lfd-daemon robot disarm`)
in `<data_dir>/<robot>.disarmed`: restarted after one, it starts disarmed until `robot arm`.

Prints one readiness line on stdout once every key is declared, so a parent process (a test,
`execute`, `demo`) can wait for it instead of sleeping. SIGTERM or SIGINT stops it in order
with exit status 0; a second signal aborts.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the headless MuJoCo Panda, talking Zenoh", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="F", help="TOML config merged over the defaults")
    p.add_argument("--robot", metavar="NAME", help="robot name in the keys (default: config)")
    p.add_argument(
        "--listen", metavar="ENDPOINT", help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447"
    )
    p.add_argument("--fast", action="store_true", help="run unpaced, as fast as possible")
    p.add_argument("--rerun", metavar="FILE", type=Path,
                   help="record the robot (links, joints, torques, reference) to this .rrd")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon import sdnotify
    from lfd_daemon.config import load_config
    from lfd_daemon.errors import InputError
    from lfd_daemon.logging_rerun.logger import saved_recording
    from lfd_daemon.logging_rerun.robot import RobotLog
    from lfd_daemon.robot.node import SimNode
    from lfd_daemon.robot.sim import PandaSim
    from lfd_daemon.signals import PARENT_ENV, StopSignals, die_with_parent
    from lfd_daemon.transport.keys import Keys
    from lfd_daemon.transport.session import listen_endpoints, open_session, session_config

    # a sim of its own (a service) keeps an operator's stop across restarts; one that a
    # command started for itself dies with it, and so does its stop
    parent = os.environ.pop(PARENT_ENV, None)
    if parent:
        die_with_parent(int(parent))

    # Zenoh's callback threads take the GIL for every message; at the default 5 ms switch
    # interval a flood of them starves the 1 kHz loop in bursts. Hand the GIL back sooner.
    sys.setswitchinterval(0.0005)

    cfg = load_config(args.config)
    zc = cfg.zenoh.for_robot(args.robot)
    keys = Keys(zc.prefix, zc.robot)
    zcfg = session_config(zc, "sim", listen=None if args.listen is None else [args.listen])
    if args.rerun is not None and not args.rerun.parent.is_dir():
        raise InputError(f"--rerun {args.rerun}: no such directory {args.rerun.parent}")
    with StopSignals() as stop, contextlib.ExitStack() as stack:
        sim = PandaSim(cfg.robot)
        view = None
        if args.rerun is not None:
            rec = stack.enter_context(saved_recording(args.rerun, kind="sim"))
            view = stack.enter_context(RobotLog(rec))
        with open_session(zcfg) as session:
            node = SimNode(
                sim, session, keys, state_hz=zc.state_hz, health_hz=zc.health_hz,
                fast=args.fast, view=view,
                latch=None if parent else Path(cfg.paths.data_dir).expanduser()
                / f"{keys.robot}.disarmed",
            )
            endpoints = " ".join(listen_endpoints(zcfg))
            print(f"lfd-daemon sim: ready on {endpoints} robot={keys.robot}", flush=True)
            sdnotify.notify_ready(f"listening on {endpoints}, robot {keys.robot}")
            try:
                node.run(stop.is_set, sdnotify.Watchdog().tick)
            finally:
                sdnotify.notify_stopping()
                node.close()
    return 0

