"""Daemon startup to the first processed frame (issue 12 goal: ≤ 3 s).

`lfd-daemon run --mode both` on the demo recording in a fresh child process, with the sim
already running in its own (as under systemd): from the spawn to the first data row of the
session's trajectory.csv (written, line-buffered, once the session has handled a frame),
polled every millisecond; then SIGTERM. Interpreter start, imports, config, MediaPipe's model,
Zenoh, Rerun, keyword spotting and the first detection are all inside. `RUNS` spawns.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lfd_daemon.bench.common import DEMO, loopback_config
from lfd_daemon.bench.figures import Figure

RUNS = 3
TIMEOUT_S = 60.0


def _first_row(runs_dir: Path) -> bool:
    for traj in runs_dir.glob("*/trajectory.csv"):
        with open(traj, "rb") as f:
            if f.read().count(b"\n") >= 2:
                return True
    return False


def startup_s(endpoint: str, tmp: Path) -> float:
    """One spawn: seconds to the first processed frame."""
    cfg = loopback_config(tmp, endpoint)
    env = dict(os.environ, LFD_RUNS_DIR=str(tmp / "runs"))
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "lfd_daemon", "run", "--config", str(cfg),
                             "--source", str(DEMO), "--mode", "both"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while not _first_row(tmp / "runs"):
            if proc.poll() is not None:
                raise RuntimeError(f"lfd-daemon run exited with {proc.returncode} before "
                                   "its first frame")
            if time.monotonic() - t0 > TIMEOUT_S:
                raise RuntimeError(f"no frame within {TIMEOUT_S:g} s")
            time.sleep(0.001)
        return time.monotonic() - t0
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_benchmarks(runs: int = RUNS) -> list[Figure]:
    from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint

    endpoint = free_tcp_endpoint()
    with SimProcess(listen=endpoint), tempfile.TemporaryDirectory(prefix="lfd-bench-") as tmp:
        times = [startup_s(endpoint, Path(tmp) / f"s{k}") for k in range(runs)]
    return [Figure.of("startup_to_first_frame_s", "s", times)]
