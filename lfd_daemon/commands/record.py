"""`lfd-daemon record`: capture a camera (and microphone) to a bundle directory, or to a
`.db3` when PATH ends so, for `process` and `run` to replay.

A live camera records until Ctrl-C / SIGTERM or --duration, with the microphone unless
--voice none; a recording given as the source is converted (frames, timestamps, audio and
transcript copied). PATH must not exist yet.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="capture a camera (and microphone) to a bundle or .db3",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True, metavar="S",
                   help="webcam[:INDEX], realsense[:SERIAL], or a recording to convert")
    p.add_argument("--voice", metavar="V", help="mic[:DEVICE] (default for a live camera) "
                   "or none")
    p.add_argument("--out", required=True, type=Path, metavar="PATH",
                   help="a new bundle directory, or X.db3 (sidecars X.wav, X.meta.json)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--config", metavar="F", help="TOML config merged over the defaults")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.commands.process import positive
    from lfd_daemon.config import load_config
    from lfd_daemon.errors import InputError
    from lfd_daemon.signals import StopSignals
    from lfd_daemon.sources import open_source
    from lfd_daemon.sources.base import LIVE_KINDS
    from lfd_daemon.sources.record import record
    from lfd_daemon.voice.audio import MicSource
    from lfd_daemon.voice.stream import parse_spec

    cfg = load_config(args.config)
    positive("--duration", args.duration)
    if args.out.exists():
        raise InputError(f"{args.out} exists: record never overwrites (choose a new --out)")
    with open_source(args.source, cfg.camera, max_depth_m=math.inf) as src:
        live = src.kind in LIVE_KINDS
        voice = parse_spec(args.voice or ("mic" if live else "none"))
        if voice.kind not in ("mic", "none"):
            raise InputError("record --voice takes mic[:DEVICE] or none (a recording given "
                             "as the source brings its own audio)")
        if voice.kind == "mic" and not live:
            raise InputError("record --voice mic needs a live camera: a recording's frames "
                             "are not on the microphone's clock")
        mic = MicSource(voice.device, cfg.voice.chunk_s).start() if voice.kind == "mic" else None
        with StopSignals() as stop:
            print(f"lfd-daemon record: {args.source} → {args.out}"
                  + (" (Ctrl-C stops)" if live else ""), flush=True)
            s = record(cfg, src, args.out, mic=mic, duration_s=args.duration, stop=stop.stop)
    audio = "" if s.audio_s is None else f", audio {s.audio_s:.1f} s"
    print(f"{s.frames} frames ({s.duration_s:.1f} s at {s.fps:g} fps"
          f"{', with depth' if s.has_depth else ''}{audio}) → {s.path}")
    return 0
