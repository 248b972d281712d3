"""`lfd-daemon demo`: the whole system on the bundled recording (recordings/synth_demo).

The headless sim in its own process and the daemon (`run --mode both`, the recording paced to
its timestamps) talk Zenoh on a loopback port: the arm follows the hand while the daemon
learns the task; then the learned task is reproduced on the same sim at a new pick and place.
With --fast: `process` and `execute --fast` in this process, no Zenoh, no pacing. Prints one
table; the Rerun files are in the run directories it names.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from lfd_daemon.config import REPO_ROOT, Config
from lfd_daemon.contracts import EndedBy, ExecuteSummary, Summary

log = logging.getLogger(__name__)
DEMO = REPO_ROOT / "recordings" / "synth_demo"
PICK = (0.5, -0.1, 0.02)  # new points in W (m), away from where the demonstration was
PLACE = (0.45, 0.15, 0.02)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the whole system on the bundled recording",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fast", action="store_true",
                   help="process and execute in this process, as fast as possible")
    p.add_argument("--out", type=Path, help="directory for the run directories "
                   "(default: a new one under paths.runs_dir)")
    p.add_argument("--config", metavar="F", help="TOML config merged over the defaults")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.commands.process import figures_table
    from lfd_daemon.config import expand, load_config
    from lfd_daemon.errors import InputError
    from lfd_daemon.execution.run import execute

    cfg = load_config(args.config)
    if not (DEMO / "meta.json").is_file():
        raise InputError(f"the demo recording is missing: {DEMO}")
    out = args.out or expand(cfg.paths.runs_dir) / f"demo-{datetime.now(UTC):%Y%m%dT%H%M%SZ}"
    pick, place = np.array(PICK), np.array(PLACE)
    if args.fast:
        from lfd_daemon.offline import process

        run_dir = out / "process"
        learned: Summary | None = process(cfg, str(DEMO), run_dir)
        s = (execute(cfg, run_dir / "skills.json", pick, place, out / "execute", fast=True)
             if (run_dir / "skills.json").is_file() else None)
    else:
        learned, run_dir, s = _live(cfg, args.config, out, pick, place)
    if learned is None:  # a signal before the daemon's session began
        return 130
    print(figures_table(learned, _robot_rows(learned, s, pick, place)))
    if s is None:
        print(f"run files → {run_dir} (open run.rrd with rerun)")
    else:
        print(f"run files → {run_dir} and {out / 'execute'} (open run.rrd in each with rerun)")
    if s is None and learned.ended_by == EndedBy.SIGNAL:
        return 130
    if s is None:
        log.error("no task was learned from the demo (see %s/summary.json)", run_dir)
        return 1
    return 0


def _live(cfg: Config, config_path: str | None, out: Path, pick: np.ndarray,
          place: np.ndarray) -> tuple[Summary | None, Path, ExecuteSummary | None]:
    """Sim process + daemon over Zenoh on a fresh loopback port, then `execute` on that sim."""
    from lfd_daemon.daemon.live import RunOptions, run_live
    from lfd_daemon.execution.run import execute
    from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
    from lfd_daemon.signals import StopSignals
    from lfd_daemon.transport.keys import Keys

    endpoint = free_tcp_endpoint()
    zc = dataclasses.replace(cfg.zenoh, listen=endpoint, connect=(endpoint,))
    cfg = dataclasses.replace(cfg, zenoh=zc,
                              paths=dataclasses.replace(cfg.paths, runs_dir=str(out)))
    with SimProcess(listen=endpoint, robot=zc.robot, config=config_path):
        with StopSignals() as stop:
            learned = run_live(cfg, RunOptions(str(DEMO)), Keys(zc.prefix, zc.robot),
                               on_started=lambda d: print(
                                   f"lfd-daemon demo: daemon session {d}", flush=True))
        if learned is None:
            return None, out, None
        run_dir = Path(learned.session)
        if (stop.is_set() or learned.ended_by == EndedBy.SIGNAL
                or not (run_dir / "skills.json").is_file()):
            return learned, run_dir, None  # stopped by a signal, or nothing learned
        # outside StopSignals, a signal interrupts the execution (it went on to the end)
        s = execute(cfg, run_dir / "skills.json", pick, place, out / "execute")
    return learned, run_dir, s


def _robot_rows(learned: Summary, s: ExecuteSummary | None, pick: np.ndarray,
                place: np.ndarray) -> list[tuple[str, str]]:
    if s is None:
        return [("execute", "not run: " + ("stopped" if learned.ended_by == EndedBy.SIGNAL
                                           else "no task learned"))]
    return [("execute at", f"pick {list(pick)}, place {list(place)} (m, base frame)"),
            ("gripper closed", _off(s.close_error_m, "pick")),
            ("gripper opened", _off(s.open_error_m, "place")),
            ("object placed", _off(s.object_error_m, "place")),
            ("arm tracking", f"RMS {s.tracking_error_rms_m * 1e3:.1f} mm over "
             f"{s.duration_s:.1f} s")]


def _off(v: float | None, point: str) -> str:
    return "never" if v is None else f"{v * 1e3:.1f} mm from the {point} point"
