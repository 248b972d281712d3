"""`lfd-daemon process`: one recording as fast as possible; writes the run files."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from lfd_daemon.config import Config
from lfd_daemon.contracts import Summary, TeleopFigures
from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics


def parse_intrinsics(text: str) -> tuple[float, float, float, float]:
    try:
        fx, fy, cx, cy = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--intrinsics wants FX,FY,CX,CY, got {text!r}") from None
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)):
        raise InputError(f"--intrinsics wants finite numbers, got {text!r}")
    if fx <= 0 or fy <= 0:
        raise InputError("--intrinsics: focal lengths must be positive")
    return fx, fy, cx, cy


def positive(name: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive number, got {value}")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("process", help="process one recording as fast as possible",
                       description=__doc__)
    p.add_argument("--source", required=True, help="recording, video, bundle dir or images:DIR")
    p.add_argument("--config", help="TOML file merged over configs/default.toml")
    p.add_argument("--max-depth", type=float, metavar="M", help="clip depth beyond M metres")
    p.add_argument("--intrinsics", metavar="FX,FY,CX,CY", help="colour intrinsics in pixels")
    p.add_argument("--fps", type=float, help="frame rate of an image folder")
    p.add_argument("--voice", metavar="V", help="mic[:DEVICE], a .wav, a transcript (.csv t,word "
                   "or .jsonl), or none; default: the recording's own audio or transcript")
    p.add_argument("--out", required=True, type=Path, help="directory for the run files")
    add_task_arguments(p)
    p.set_defaults(func=run)


def add_task_arguments(p: argparse.ArgumentParser) -> None:
    """--task/--task-root, the same for `process` and `run`."""
    p.add_argument("--task", metavar="NAME", help="also teach task library NAME: each cycle "
                   "added (through the quality gate) and saved at its release; a spoken "
                   "\"undo\" (voice.keywords) drops the last one")
    p.add_argument("--motion", metavar="NAME", help="also learn the demonstration as motion "
                   "skill NAME (its whole valid track, or between spoken start/stop), absorbed "
                   "into <task root>/motions.json")
    p.add_argument("--task-root", type=Path, metavar="DIR",
                   help="task libraries and motions.json here (default <paths.data_dir>/tasks)")


def task_root(cfg: Config, args: argparse.Namespace) -> Path:
    from lfd_daemon.config import expand

    return expand(cfg.paths.data_dir) / "tasks" if args.task_root is None else args.task_root


def task_of_run(cfg: Config, args: argparse.Namespace) -> str | None:
    """--task: where the library the run taught stands now, after the figures."""
    if args.task is None:
        return None
    from lfd_daemon.commands.tasks import library_line

    root = task_root(cfg, args)
    return f"task {library_line(root, args.task)} → {root / args.task}"


def learn_motion_of_run(cfg: Config, args: argparse.Namespace, run_dir: Path) -> str | None:
    """--motion: the run's track absorbed into the motion file; what was learned."""
    if args.motion is None:
        return None
    from lfd_daemon.commands.motion import learn_into

    root = task_root(cfg, args)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create {root}: {e.strerror}") from None
    return learn_into(cfg, args.motion, [run_dir], root / "motions.json")


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config

    cfg = load_config(args.config)
    intr = None
    if args.intrinsics:
        fx, fy, cx, cy = parse_intrinsics(args.intrinsics)
        intr = Intrinsics(fx, fy, cx, cy, 0, 0)
    positive("--max-depth", args.max_depth)
    positive("--fps", args.fps)
    spec = args.source.removeprefix("images:")
    if Path(args.out).resolve() == Path(spec).resolve():
        raise InputError(f"--out {args.out} is the recording itself: give the run a directory "
                         "of its own")
    if args.motion is not None:
        from lfd_daemon.commands.motion import check_name

        check_name(args.motion)
    from lfd_daemon.offline import process

    s = process(cfg, args.source, args.out, intrinsics=intr, fps=args.fps,
                max_depth_m=args.max_depth, voice=args.voice, task=args.task,
                task_root=args.task_root)
    print(figures_table(s))
    print(f"run files → {args.out}")
    task = task_of_run(cfg, args)
    if task is not None:
        print(task)
    motion = learn_motion_of_run(cfg, args, args.out)
    if motion is not None:
        print(motion)
    return 0


def figures_table(s: Summary, more: list[tuple[str, str]] | None = None) -> str:
    """The run's figures (and `more` rows after them), one per line, for the terminal."""
    rows = [("frames", f"{s.frames}"),
            ("detected", f"{s.detection_rate:.1%}"),
            ("valid", f"{s.valid_rate:.1%}"),
            ("depth sources", ", ".join(f"{k} {v}" for k, v in s.depth_sources.items() if v)),
            ("wall time", f"{s.wall_s:.1f} s ({s.frames / max(s.wall_s, 1e-9):.1f} fps)")]
    rows += [(f"latency {k}", f"p50 {v.p50_ms:.1f} ms, p99 {v.p99_ms:.1f} ms")
             for k, v in s.latency.items()]
    acc = s.accuracy
    if acc and acc.median_mm is None:
        rows.append(("tip error vs truth", "n/a (no valid frame with the hand in view)"))
    elif acc:
        rows.append(("tip error vs truth", f"median {acc.median_mm:.1f} mm, "
                     f"p95 {acc.p95_mm:.1f} mm, valid in view {acc.valid_in_view:.1%}"))
    rows.append(("voice events", f"{s.voice_events}"))
    rows.append(("segments", ", ".join(f"{k} {v}" for k, v in s.segments.items()) or "none"))
    for name, sk in s.skills.items():
        rmse = sk.reproduction_rmse_m
        rows.append((f"skill {name}", f"{sk.demonstrations} demonstration(s), reproduction "
                     + ("RMSE n/a" if rmse is None else f"RMSE {rmse * 1e3:.2f} mm")))
    if s.notices:
        rows.append(("notices", ", ".join(f"{k} {v}" for k, v in s.notices.items())))
    if s.teleop is not None:
        rows.append(("teleop", teleop_line(s.teleop)))
    rows += more or []
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def teleop_line(t: TeleopFigures) -> str:
    """What the robot made of the targets: a link that never came up or was lost is said
    here, not only in the log lines the run printed while it went on."""
    if t.robot_states == 0:
        return f"{t.targets_sent} targets sent, no robot state came back (no robot answered)"
    line = (f"{t.targets_sent} targets sent, {t.robot_states} robot states back, "
            f"{t.robot_rejected} rejected")
    link = t.robot_link
    if link.lost:
        line += (f"; link lost {link.lost} time(s), {link.without_states_s:.1f} s without "
                 "states" + ("" if link.up else ", down at the end"))
    if link.other_stream:
        line += (f"; followed another stream {link.other_stream} time(s), "
                 f"{link.other_stream_s:.1f} s")
    return line
