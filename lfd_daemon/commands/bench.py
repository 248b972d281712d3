"""`lfd-daemon bench`: the performance benchmarks of every stage, as one table.

Each figure is the median of its samples with their range and, where it is measured beside
a reference (the same work done another way), the reference's median and the ratio. `--json`
writes them as `{area: [{name, unit, median, min, max, reference_name, reference_median,
ratio}, ...]}`.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from lfd_daemon.bench import AREAS
from lfd_daemon.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the performance benchmarks", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", type=Path, metavar="F", help="also write the figures as JSON")
    p.add_argument("--only", choices=list(AREAS), action="append", help="run only these areas")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.json is not None and not args.json.parent.is_dir():
        raise InputError(f"--json {args.json}: its directory does not exist")
    results: dict[str, list[dict]] = {}
    for area in args.only or AREAS:
        figures = importlib.import_module(f"lfd_daemon.bench.{AREAS[area]}").run_benchmarks()
        results[area] = [f.to_json() for f in figures]
        for f in figures:
            ref = "" if f.ratio is None else f"  {f.ratio:.3g}× {f.reference_name}"
            print(f"{area:<13} {f.name:<36} {f.median:>12.4g} {f.unit:<5} "
                  f"[{f.min:.4g}, {f.max:.4g}]{ref}", flush=True)
    if args.json:
        from lfd_daemon.files import atomic_write_json

        atomic_write_json(args.json, results)
    return 0
