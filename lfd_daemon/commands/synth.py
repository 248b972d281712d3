"""`lfd-daemon synth`: a synthetic RGB-D + audio recording with ground truth.

A real hand photo is composited onto a textured scene along a pick-and-place path (or, with
`--path s | c | line`, one free-form motion: a demonstration of a motion skill), with depth
noise, flying pixels, holes, fingertip depth dropouts, misregistered depth and no-hand
episodes, and keywords spoken inside other speech. `--out` may be given twice (a bundle
directory and a `.db3`): both are written from one rendering, so they hold the same frames.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
from pathlib import Path

from lfd_daemon.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="a synthetic RGB-D + audio recording with ground truth",
                       description=__doc__)
    p.add_argument("--photo", required=True, type=Path,
                   help="a hand photo on a plain background (annotations.json beside it is used)")
    p.add_argument("--out", required=True, action="append", type=Path, metavar="PATH",
                   help="a bundle directory, or X.db3 (sidecars X.wav, X.transcript.csv, "
                        "X.truth.json); repeat for both")
    p.add_argument("--seed", type=int, default=0, help="fixes everything (default 0)")
    p.add_argument("--config", help="TOML file merged over configs/default.toml ([synth])")
    p.add_argument("--duration", type=float, metavar="S", help="keep only the first S seconds")
    p.add_argument("--distance", type=float, metavar="M", help="typical hand depth (m)")
    p.add_argument("--cycles", type=int, help="pick-and-place cycles")
    p.add_argument("--fps", type=float, help="frame rate")
    p.add_argument("--size", metavar="WxH", help="image size in pixels, e.g. 424x240")
    p.add_argument("--hand-size", type=float, metavar="M",
                   help="wrist → middle MCP in metres (default: [tracking] hand_size_m)")
    p.add_argument("--no-audio", action="store_true", help="no audio.wav or transcript")
    p.add_argument("--path", default="pick-place", choices=("pick-place", "s", "c", "line"),
                   help="pick-place cycles (default), or one S-, C-shaped or straight motion "
                        "whose true shape goes into the truth; each seed varies it")
    p.add_argument("--turn", action="store_true",
                   help="the hand turns along the path (±60° in the image plane, ±25° tilted "
                        "out of it, in perspective); its orientation goes into the truth")
    p.add_argument("--pinch", action="store_true",
                   help="the thumb and index close at each grasp and open after the release "
                        "(a warp of the photo); the thumb-index aperture goes into the truth")
    p.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size wants WxH in pixels, got {text!r}") from None
    return w, h


def _positive(name: str, v: float | None) -> None:
    if v is not None and not (math.isfinite(v) and v > 0):
        raise InputError(f"--{name} must be a positive number, got {v}")


def _in_range(option: str, cls: type, name: str, value: float) -> None:
    """An option that overrides a setting has the setting's range (no 100000x100000 frames)."""
    from lfd_daemon.config import field_range_error

    err = field_range_error(cls, name, value, option)
    if err is not None:
        raise InputError(str(err))


def _outputs(outs: list[Path]) -> list[Path]:
    db3 = [o for o in outs if o.suffix == ".db3"]
    bundles = [o for o in outs if o.suffix != ".db3"]
    if len(db3) > 1 or len(bundles) > 1:
        raise InputError("--out: at most one bundle directory and one .db3")
    for o in bundles:
        if o.exists() and not o.is_dir():
            raise InputError(f"--out {o}: exists and is not a directory")
    for o in db3:
        if o.is_dir():
            raise InputError(f"--out {o}: is a directory")
    return outs


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import SynthConfig, TrackingConfig, load_config
    from lfd_daemon.synth.generate import SynthSpec, plan, write

    cfg = load_config(args.config)
    for name in ("duration", "distance", "fps", "hand_size"):
        _positive(name.replace("_", "-"), getattr(args, name))
    over: dict = {}
    if args.distance is not None:
        over["distance_m"] = args.distance
    if args.cycles is not None:
        over["cycles"] = args.cycles
    if args.fps is not None:
        over["fps"] = args.fps
    if args.size is not None:
        over["width"], over["height"] = _size(args.size)
    for name, value in over.items():
        option = {"distance_m": "--distance", "width": "--size width",
                  "height": "--size height"}.get(name, f"--{name}")
        _in_range(option, SynthConfig, name, value)
    if args.hand_size is not None:
        _in_range("--hand-size", TrackingConfig, "hand_size_m", args.hand_size)
    synth_cfg = dataclasses.replace(cfg.synth, **over)
    outs = _outputs(args.out)
    if not args.photo.is_file():
        raise InputError(f"--photo {args.photo}: no such file")
    hand = cfg.tracking.hand_size_m if args.hand_size is None else args.hand_size
    syn = plan(SynthSpec(args.photo, synth_cfg, hand, args.seed, args.duration,
                         audio=not args.no_audio, turn=args.turn, pinch=args.pinch,
                         path=args.path))
    if not syn.truth["photo"]["index_tip_visible"]:
        logging.getLogger("lfd-daemon.synth").warning(
            "%s: the index fingertip is hidden in this photo; the truth still follows its "
            "annotated landmark", args.photo.name)
    files = write(syn, outs)  # an OSError mid-way (a full disk): its file and errno, exit 1
    eps = syn.truth["episodes"]
    print(f"{len(syn.t)} frames ({syn.t[-1]:.1f} s, {synth_cfg.width}x{synth_cfg.height} @ "
          f"{synth_cfg.fps:g} fps), hand {hand * 100:.1f} cm from {args.photo.name}, seed "
          f"{args.seed}; episodes: " + ", ".join(f"{len(v)} {k}" for k, v in eps.items())
          + " → " + ", ".join(str(o) for o in outs))
    for f in files:
        if f.suffix == ".json" and f.name.endswith("truth.json"):
            print(f"truth: {f}")
    return 0
