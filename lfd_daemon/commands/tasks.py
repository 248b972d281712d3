"""`lfd-daemon tasks ...`: the task libraries under `<paths.data_dir>/tasks` (or `--root`).

list | show NAME | add NAME RUN_DIR... | remove NAME DEMO | undo NAME | reset NAME |
accept NAME DEMO | export NAME --format lerobot|rerun --out DIR. A changing verb holds the
library's lock and saves once at its end, so a failed one changes nothing on disk.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from lfd_daemon.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tasks", help="the task libraries that grow across sessions")
    p.add_argument("--root", metavar="DIR", help="libraries here (default <paths.data_dir>/tasks)")
    p.add_argument("--config", help="TOML file merged over configs/default.toml")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", parser_class=type(p))
    verbs.required = True
    verbs.add_parser("list", help="every task library, one line each")
    verbs.add_parser("show", help="a library's demonstrations and skills").add_argument("name")
    a = verbs.add_parser("add", help="add the cycles of run directories (process or run)")
    a.add_argument("name")
    a.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    for verb, what in (("remove", "drop one demonstration"),
                       ("accept", "absorb a held-back demonstration")):
        v = verbs.add_parser(verb, help=what)
        v.add_argument("name")
        v.add_argument("demo", metavar="DEMO", help="the demonstration's id (see show)")
    verbs.add_parser("undo", help="drop the demonstration added last").add_argument("name")
    verbs.add_parser("reset", help="forget every demonstration").add_argument("name")
    x = verbs.add_parser("export", help="the learned demonstrations as a dataset")
    x.add_argument("name")
    x.add_argument("--format", required=True, choices=("lerobot", "rerun"),
                   help="a LeRobot v2.1 dataset, or one .rrd per demonstration")
    x.add_argument("--out", required=True, metavar="DIR", help="a new directory")
    p.set_defaults(func=run)


def _root(args: argparse.Namespace) -> Path:
    if args.root:
        return Path(args.root).expanduser()
    from lfd_daemon.config import load_config

    return Path(load_config(args.config).paths.data_dir).expanduser() / "tasks"


def _demo_id(text: str) -> int:
    if not text.isdigit():
        raise InputError(f"demonstration id {text!r}: expected a number (see tasks show)")
    return int(text)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.library import GateBounds, TaskLibrary

    root = _root(args)
    if args.verb == "list":
        return _list(root)
    if args.verb == "show":
        print(_show(TaskLibrary.read(root, args.name)))
        return 0
    if args.verb == "export":
        return _export(args, TaskLibrary.read(root, args.name))
    if args.verb == "add":
        from lfd_daemon.config import load_config
        from lfd_daemon.library.runs import read_run

        runs = [read_run(Path(d)) for d in args.run_dirs]  # every input checked first
        bounds = GateBounds.from_config(load_config(args.config).skills)
        with TaskLibrary.open(root, args.name, create=runs[0][0], bounds=bounds) as lib:
            for _, cycles in runs:
                for c in cycles:
                    e = lib.add_cycle(c)
                    print(f"demonstration {e.id}: {e.status}" + (f" ({e.reason})"
                                                                 if e.reason else ""))
            lib.save()
        return 0
    with TaskLibrary.open(root, args.name) as lib:
        if args.verb == "remove":
            e = lib.remove(_demo_id(args.demo))
            print(f"removed demonstration {e.id}")
        elif args.verb == "undo":
            e = lib.undo()
            print(f"removed demonstration {e.id} (the last added)")
        elif args.verb == "accept":
            e = lib.accept(_demo_id(args.demo))
            print(f"accepted demonstration {e.id}")
        else:
            print(f"forgot {lib.reset()} demonstrations")
        lib.save()
    return 0


def _export(args: argparse.Namespace, lib: Any) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.library.export import export_lerobot, export_rerun, source_frames
    from lfd_daemon.teleop import Gripper

    cfg = load_config(args.config)
    gripper = Gripper(open_m=cfg.robot.gripper_max_width_m)

    def frames(e: Any) -> Any:
        return source_frames(e, cfg.camera)

    out = Path(args.out)
    if args.format == "lerobot":
        s = export_lerobot(lib, out, lib.name, gripper, frames)
    else:
        s = export_rerun(lib, out, gripper, frames)
    print(f"{s['episodes']} episodes, {s['frames']} frames at {s['fps']} fps → {out}")
    return 0


def library_line(root: Path, name: str) -> str:
    """One library in a line: its demonstrations, those held back, each skill's count."""
    from lfd_daemon.library import TaskLibrary

    lib = TaskLibrary.read(root, name)
    held = sum(e.status == "held" for e in lib.entries)
    skills = ", ".join(f"{k} {s.count}" for k, s in lib.task().skills.items())
    return f"{name}: {len(lib.entries)} demonstrations ({held} held back); {skills}"


def _list(root: Path) -> int:
    names = sorted(p.name for p in root.iterdir() if (p / "skills.json").is_file()) \
        if root.is_dir() else []
    if not names:
        print(f"no task libraries in {root}")
    for name in names:
        print(library_line(root, name))
    return 0


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _show(lib: Any) -> str:
    task = lib.task()
    lines = [f"task {lib.name} ({lib.path})",
             "skills: " + ", ".join(f"{k} {s.count}" for k, s in task.skills.items())]
    for name, rmse in task.reproduction_rmse().items():
        lines.append(f"  {name}: reproduction RMSE {rmse * 1e3:.2f} mm")
    lines.append(f"{len(lib.entries)} demonstrations (id status session cycle: per skill "
                 "shape/duration ratio/valid)")
    for e in lib.entries:
        q = "  ".join(f"{k} {_fmt(v.shape, '.3f')}/{_fmt(v.duration_ratio, '.2f')}/"
                      f"{v.valid:.2f}" for k, v in e.quality.items())
        lines.append(f"  {e.id:3d} {e.status:8s} {Path(e.cycle.session).name} "
                     f"{e.cycle.cycle}: {q}")
        if e.reason:
            lines.append(f"      {'held back' if e.status == 'held' else 'was held'}: {e.reason}")
    return "\n".join(lines)
