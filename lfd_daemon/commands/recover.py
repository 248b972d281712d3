"""`lfd-daemon recover SESSION_DIR`: landmarks.npz and summary.json of a killed `run`."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recover", help="rebuild a killed run's landmarks.npz and summary.json",
                       description=__doc__)
    p.add_argument("session", type=Path, metavar="SESSION_DIR")
    p.add_argument("--config", help="TOML config the run used (for its tracked point)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.session.recover import recover

    s = recover(load_config(args.config), args.session)
    print(f"recovered {s.frames} frames, {s.voice_events} voice events → {args.session}")
    return 0
