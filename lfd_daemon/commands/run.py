"""`lfd-daemon run`: the live daemon (what systemd starts).

Watches a camera (or a recording, paced to its own timestamps) and listens (microphone, or a
recording's audio or transcript); tracks the hand, segments and learns the demonstration
(--mode learn), teleoperates the robot over Zenoh (--mode teleop), or both. Each start is a
new session directory under paths.runs_dir (printed on stdout), streamed as it goes.
SIGTERM or SIGINT stops it cleanly with every file flushed and exit status 0; a second
signal aborts at once. A stage failing mid-session (camera, MediaPipe, keyword spotting,
Rerun, Zenoh) ends it with the files of what it had and exit status 1, naming the stage.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the live daemon (what systemd starts)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="F", help="TOML config merged over the defaults")
    p.add_argument("--source", metavar="S", default="webcam",
                   help="webcam[:INDEX], realsense[:SERIAL], images:DIR, a .bag/.db3 "
                   "recording, a video or a bundle directory (recordings play in real time; "
                   "default: webcam)")
    p.add_argument("--voice", metavar="V", help="mic[:DEVICE], a .wav, a transcript or none; "
                   "default: a recording's own audio or transcript, a live camera's microphone")
    p.add_argument("--mode", choices=("teleop", "learn", "both"), default="both",
                   help="teleoperate the robot, learn skills, or both (default)")
    p.add_argument("--rerun", metavar="R", help="also stream to a live viewer: spawn, "
                   "connect[:URL] or serve[:PORT] (serve: no authentication, opt-in); "
                   "run.rrd is always saved (save)")
    p.add_argument("--robot", metavar="NAME", help="robot name in the keys (default: config)")
    p.add_argument("--max-depth", type=float, metavar="M", help="clip depth beyond M metres")
    from lfd_daemon.commands.process import add_task_arguments

    add_task_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon import heap

    with heap.paused():  # until the session has started (`LiveRun._start`)
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from lfd_daemon.commands.process import figures_table, learn_motion_of_run, task_of_run
    from lfd_daemon.config import load_config
    from lfd_daemon.daemon.sinks import parse_sink
    from lfd_daemon.errors import InputError
    from lfd_daemon.sources.base import LIVE_KINDS
    from lfd_daemon.transport.keys import Keys

    cfg = load_config(args.config)
    if args.max_depth is not None and args.max_depth <= 0:
        raise InputError("--max-depth must be positive")
    if args.task is not None and args.mode == "teleop":
        raise InputError("--task teaches a task library: it needs --mode learn or both")
    if args.motion is not None:
        from lfd_daemon.commands.motion import check_name

        check_name(args.motion)
    zc = cfg.zenoh.for_robot(args.robot)
    cfg = dataclasses.replace(cfg, zenoh=zc)
    keys = Keys(zc.prefix, zc.robot)
    sink = parse_sink(args.rerun)
    voice = args.voice
    if voice is None and args.source.split(":")[0] in LIVE_KINDS:
        voice = "mic"
    from lfd_daemon.daemon.live import RunOptions, run_live

    opts = RunOptions(args.source, voice, args.mode, sink, args.max_depth, args.task,
                      args.task_root)
    summary = run_live(cfg, opts, keys,
                       on_started=_started)
    if summary is None:
        print("stopped by a signal before the session began")
        return 0
    print(figures_table(summary))
    print(f"ended by {summary.ended_by}; run files → {summary.session}")
    task = task_of_run(cfg, args)
    if task is not None:
        print(task)
    from pathlib import Path

    motion = learn_motion_of_run(cfg, args, Path(summary.session))
    if motion is not None:
        print(motion)
    return 0


def _started(out: object) -> None:
    from lfd_daemon.sdnotify import notify_ready

    print(f"lfd-daemon run: session {out}", flush=True)
    notify_ready(f"session {out}")  # Type=notify: every resource is open, frames flow
