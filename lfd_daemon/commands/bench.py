"""`lfd-daemon bench`: the performance benchmarks of every stage, as one table."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from lfd_daemon.bench import AREAS
from lfd_daemon.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the performance benchmarks", description=__doc__)
    p.add_argument("--json", type=Path, metavar="F", help="also write the figures as JSON")
    p.add_argument("--only", choices=list(AREAS), action="append", help="run only these areas")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.json is not None and not args.json.parent.is_dir():
        raise InputError(f"--json {args.json}: its directory does not exist")
    results: dict[str, dict[str, float]] = {}
    for area in args.only or AREAS:
        figures = importlib.import_module(f"lfd_daemon.bench.{AREAS[area]}").run_benchmarks()
        results[area] = figures
        for name, value in figures.items():
            print(f"{area:<13} {name:<36} {value:>12.4g}", flush=True)
    if args.json:
        from lfd_daemon.files import atomic_write_json

        atomic_write_json(args.json, results)
    return 0
