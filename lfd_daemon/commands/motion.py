"""`lfd-daemon motion learn`: one motion skill NAME from processed runs (their trajectory.csv).

Each RUN_DIR is one demonstration: its whole valid track, or the part between the first
"start" and the next "stop" event of its voice.jsonl when both were heard. The skill is
added to --out (created, or read and extended: a further demonstration of NAME is absorbed
into the statistics already there).
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from lfd_daemon.config import Config
from lfd_daemon.errors import InputError

START_WORD, STOP_WORD = "start", "stop"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("motion", help="learn a free-form motion skill from runs",
                       description=__doc__)
    verbs = p.add_subparsers(dest="verb", metavar="VERB", parser_class=type(p))
    verbs.required = True
    lp = verbs.add_parser("learn", help="learn NAME from RUN_DIRs (one demonstration each)")
    lp.add_argument("name", metavar="NAME", help="the motion's name (letters, digits, _ -)")
    lp.add_argument("runs", metavar="RUN_DIR", nargs="+", type=Path,
                    help="output directories of `process`")
    lp.add_argument("--out", required=True, type=Path, metavar="MOTIONS.json",
                    help="the motion skills file (extended when it exists)")
    lp.add_argument("--config", help="TOML merged over configs/default.toml (calibration, "
                                     "[skills], [segmentation])")
    lp.set_defaults(func=run)


def voice_window(run_dir: Path) -> tuple[float, float] | None:
    """(t of the first "start", t of the next "stop") from the run's voice.jsonl, if both."""
    f = run_dir / "voice.jsonl"
    if not f.is_file():
        return None
    try:
        events = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
        starts = [float(e["t_start"]) for e in events if e.get("word") == START_WORD]
        stops = [float(e["t_start"]) for e in events if e.get("word") == STOP_WORD]
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{f}: malformed voice events ({e})") from None
    if not starts:
        return None
    after = [t for t in stops if t > starts[0]]
    return (starts[0], after[0]) if after else None


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config

    check_name(args.name)
    out: Path = args.out
    if out.is_dir() or not out.parent.is_dir():
        raise InputError(f"--out {out}: not a file in an existing directory")
    print(learn_into(load_config(args.config), args.name, args.runs, out))
    return 0


def check_name(name: str) -> str:
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise InputError(f"motion name {name!r}: use letters, digits, _ and -")
    return name


def learn_into(cfg: Config, name: str, runs: list[Path], out: Path) -> str:
    """Each run directory one demonstration of motion `name`, absorbed into the motion file
    `out` (created, or read and extended); what was learned, in one line. Every input is
    checked before `out` is written (atomically)."""
    import numpy as np

    from lfd_daemon.files import atomic_write_json
    from lfd_daemon.session.runfiles import read_trajectory
    from lfd_daemon.skills import DmpParams
    from lfd_daemon.skills.motion import TrackRules, from_dict, learn_motion, to_dict, track_demo

    check_name(name)
    c, seg = cfg.skills, cfg.segmentation
    params = DmpParams(n_weights=c.n_weights, n_samples=c.n_samples, alpha_y=c.alpha_y,
                       beta_y=c.beta_y, ridge=c.ridge, dt_s=c.dt_s)
    rules = TrackRules(seg.smooth_accel_std, seg.smooth_meas_std_m, seg.max_gap_s,
                       c.min_duration_s, c.min_samples)
    T = np.asarray(cfg.calibration.T_base_camera, float)
    demos = []
    for r in runs:
        f = r / "trajectory.csv"
        if not f.is_file():
            raise InputError(f"{r}: no trajectory.csv (not a run directory of `process`)")
        try:
            with warnings.catch_warnings():  # an empty file is refused below, in one line
                warnings.simplefilter("ignore", UserWarning)
                traj = read_trajectory(f)
        except ValueError as e:
            raise InputError(f"{f}: not a trajectory ({e})") from None
        demos.append(track_demo(traj, T, params.n_samples, rules, voice_window(r), str(f)))
    skills = {}
    if out.exists():
        try:
            skills = from_dict(json.loads(out.read_text()), str(out))
        except (OSError, ValueError) as e:
            raise InputError(f"{out}: cannot read the motion file ({e})") from None
    old = skills.get(name)
    if old is not None and old.params != params:
        raise InputError(f"{out}: motion {name!r} was learned with other [skills] settings")
    skills[name] = learn_motion(name, demos, params, old)
    atomic_write_json(out, to_dict(skills))
    sk = skills[name]
    return (f"motion {name!r}: {len(demos)} demonstration(s) absorbed, {sk.count} in all, mean "
            f"duration {sk.defaults()[0]:.2f} s, reproduction RMS "
            f"{1e3 * sk.reproduction_rmse(dict(enumerate(demos, sk.count - len(demos)))):.1f}"
            f" mm → {out}")
