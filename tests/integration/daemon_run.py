"""`lfd-daemon run` as a real child process, for the integration tests that drive it: its
config (Zenoh on a loopback endpoint), the child with its pipes drained, its run files read
back, and a teleop session against the real sim process."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_daemon.config import REPO_ROOT, Config, load_config
from lfd_daemon.messages import RobotState
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER, read_trajectory
from lfd_daemon.transport.codec import decode_state
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink
from lfd_daemon.transport.session import open_session, session_config

DEMO = REPO_ROOT / "recordings" / "synth_demo"
SESSION_PREFIX = "lfd-daemon run: session "
# the demo's hand path lands inside the sim's workspace box with the camera shifted so
T_TELEOP = [[0.0, 0.0, 1.0, -0.15], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.3],
            [0.0, 0.0, 0.0, 1.0]]


def write_config(tmp: Path, endpoint: str, calibration: list | None = None,
                 extra: str = "") -> Path:
    """`tmp/cfg.toml`: Zenoh listening on and connecting to `endpoint`, the calibration if
    given, then `extra` (more TOML sections)."""
    text = f'[zenoh]\nlisten = "{endpoint}"\nconnect = ["{endpoint}"]\n'
    if calibration is not None:
        text += f"[calibration]\nT_base_camera = {json.dumps(calibration)}\n"
    path = tmp / "cfg.toml"
    path.write_text(text + extra)
    return path


@contextlib.contextmanager
def sim_and_link(tmp: Path, calibration: list | None = None, extra: str = "",
                 on_state: typing.Callable[[RobotState, float], None] | None = None
                 ) -> typing.Iterator[tuple[Path, Config, typing.Any, RobotLink]]:
    """A sim process (config `write_config(tmp, ..., calibration, extra)`) and a Zenoh
    session with a link on it: (config path, config, session, link)."""
    ep = free_tcp_endpoint()
    cfg_path = write_config(tmp, ep, calibration, extra)
    cfg = load_config(cfg_path)
    with SimProcess(listen=ep, config=cfg_path), \
            open_session(session_config(cfg.zenoh, "node")) as z, \
            RobotLink(z, Keys(), on_state) as link:
        yield cfg_path, cfg, z, link


class Daemon:
    """`lfd-daemon run` in a child process; its session directory from the startup line.

    Both pipes are drained by threads from the start: a child blocked on a full stderr pipe
    (MediaPipe and zenoh log there) would look like a hang."""

    def __init__(self, tmp: Path, cfg: Path, *args: str) -> None:
        env = dict(os.environ, LFD_RUNS_DIR=str(tmp / "runs"))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "lfd_daemon", "run", "--config", str(cfg), *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._pumps = [threading.Thread(target=self._pump, args=(self.proc.stdout, True),
                                        daemon=True),
                       threading.Thread(target=self._pump, args=(self.proc.stderr, False),
                                        daemon=True)]
        for t in self._pumps:
            t.start()

    def _pump(self, stream: typing.TextIO, is_stdout: bool) -> None:
        for line in stream:
            if is_stdout:
                self.stdout.append(line)
                self.lines.put(line)
            else:
                self.stderr.append(line)

    def session(self, timeout_s: float = 60.0) -> Path:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    self._pumps[1].join(2.0)
                    raise AssertionError("".join(self.stderr)) from None
                continue
            if line.startswith(SESSION_PREFIX):
                return Path(line[len(SESSION_PREFIX):].strip())
        self.proc.kill()
        self._pumps[1].join(2.0)
        raise AssertionError("no session line; stderr:\n" + "".join(self.stderr[-30:]))

    def wait(self, timeout_s: float = 60.0) -> tuple[int, str]:
        try:
            rc = self.proc.wait(timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        for t in self._pumps:
            t.join(5.0)
        return rc, "".join(self.stderr)


def entities(rrd: Path) -> set[str]:
    import rerun as rr

    schema = rr.dataframe.load_recording(str(rrd)).schema()
    return {str(c.entity_path) for c in schema.component_columns()}


def check_files(out: Path) -> tuple[np.ndarray, dict]:
    """Every run file is there and parses; trajectory rows match the landmarks."""
    assert (out / "trajectory.csv").read_text().splitlines()[0] == TRAJECTORY_HEADER
    traj = read_trajectory(out / "trajectory.csv")
    lm = np.load(out / "landmarks.npz")
    assert lm["xyz"].shape == (traj.shape[0], 21, 3)
    np.testing.assert_array_equal(lm["t"], traj[:, 0])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == traj.shape[0]
    for line in (out / "voice.jsonl").read_text().splitlines():
        assert set(json.loads(line)) == {"word", "t_start", "t_end", "t", "conf", "engine"}
    assert (out / "run.rrd").stat().st_size > 10_000
    return traj, summary


@dataclass(frozen=True)
class TeleopRun:
    cfg: Config
    out: Path  # the session directory
    traj: np.ndarray
    summary: dict
    states: list[RobotState]  # what the sim published during the run


def teleop(tmp: Path, source: Path, extra_config: str = "") -> TeleopRun:
    """`run --mode teleop` on `source` (calibrated with `T_TELEOP`, `extra_config` appended)
    driving a real sim process on loopback; exit 0 and the run files checked."""
    ep = free_tcp_endpoint()
    cfg_path = write_config(tmp, ep, T_TELEOP, extra_config)
    cfg = load_config(cfg_path)
    states: list[RobotState] = []
    with SimProcess(listen=ep, config=cfg_path), \
            open_session(session_config(cfg.zenoh, "node")) as z:
        sub = z.declare_subscriber(Keys().state,
                                   lambda s: states.append(decode_state(s.payload.to_bytes())))
        d = Daemon(tmp, cfg_path, "--source", str(source), "--mode", "teleop")
        out = d.session()
        rc, err = d.wait()
        time.sleep(0.3)
        sub.undeclare()
    assert rc == 0, err
    traj, summary = check_files(out)
    return TeleopRun(cfg, out, traj, summary, states)


@contextlib.contextmanager
def sigint_not_ignored() -> Iterator[None]:
    """A child started from a background job of a shell without job control inherits SIGINT
    ignored, and Python then installs no KeyboardInterrupt for it, rightly: a Ctrl-C there is
    the script's, not the job's. Children started here get the signal as a terminal would."""
    before = signal.getsignal(signal.SIGINT)
    if before is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)
