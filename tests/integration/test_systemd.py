"""The systemd units: `systemd-analyze verify` accepts them and `security` rates them ≤ 2.0,
they run as a dedicated user with restart on failure (not after a configuration error),
notify readiness and feed a watchdog, and their command lines parse with the real CLI."""

from __future__ import annotations

import configparser
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lfd_daemon.cli import build_parser
from lfd_daemon.config import REPO_ROOT

UNITS = {"lfd-daemon.service": "run", "lfd-sim.service": "sim"}
INSTALLED = "/opt/lfd-daemon/.venv/bin/lfd-daemon"


def _service(name: str) -> configparser.SectionProxy:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment, method-assign]
    cp.read(REPO_ROOT / "systemd" / name)
    return cp["Service"]


@pytest.mark.parametrize("name", sorted(UNITS))
def test_unit_runs_unprivileged_and_restarts_on_failure(name):
    s = _service(name)
    assert s["User"] == "lfd" and s["Group"] == "lfd"
    assert s["Restart"] == "on-failure"
    # slow enough to stay under the default start limit (5 in 10 s): retried, never given up
    assert int(s["RestartSec"]) >= 3
    assert s["NoNewPrivileges"] == "yes"
    assert s["KillSignal"] == "SIGTERM"
    argv = shlex.split(s["ExecStart"])
    assert argv[0] == INSTALLED and argv[1] == UNITS[name]
    build_parser().parse_args(argv[1:])  # exits (SystemExit) on an option the CLI lacks


@pytest.mark.parametrize("name", sorted(UNITS))
def test_unit_notifies_has_a_watchdog_and_does_not_restart_on_bad_config(name):
    s = _service(name)
    assert s["Type"] == "notify" and s["NotifyAccess"] == "main"
    assert 1 <= int(s["WatchdogSec"]) <= 30
    assert s["RestartPreventExitStatus"] == "2"  # it restarted every 5 s forever


def _installed_copies(tmp_path) -> list[str]:
    """The units with ExecStart pointing at this checkout's console script (verify and
    security check that it exists)."""
    script = Path(sys.executable).parent / "lfd-daemon"
    if not script.is_file():
        pytest.skip(f"{script} not installed (pip install -e .)")
    paths = []
    for name in UNITS:
        text = (REPO_ROOT / "systemd" / name).read_text().replace(INSTALLED, str(script))
        (tmp_path / name).write_text(text)
        paths.append(str(tmp_path / name))
    return paths


@pytest.mark.parametrize("name", sorted(UNITS))
def test_systemd_analyze_security_exposure_at_most_2(tmp_path, name, figures):
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (no systemd on this machine)")
    path = next(p for p in _installed_copies(tmp_path) if p.endswith(name))
    r = subprocess.run([tool, "security", "--offline=yes", path], capture_output=True,
                       text=True, timeout=60)
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", r.stdout)
    assert m is not None, r.stdout + r.stderr
    exposure = float(m.group(1))
    figures.record(f"{name}_exposure", exposure, "", "<= 2.0")  # 7.0 and 7.6 before
    assert exposure <= 2.0


def test_sysusers_declares_the_user():
    lines = [ln.split() for ln in (REPO_ROOT / "systemd" / "lfd-daemon.sysusers.conf")
             .read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0][:3] == ["u", "lfd", "-"]


def test_systemd_analyze_verify(tmp_path):
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (no systemd on this machine)")
    paths = _installed_copies(tmp_path)
    r = subprocess.run([tool, "verify", *paths], capture_output=True, text=True, timeout=60)
    # verify exits 0 on settings it ignores; it says so on stderr, which must stay empty
    problems = [ln for ln in r.stderr.splitlines() if str(tmp_path) in ln or "lfd" in ln]
    assert r.returncode == 0 and not problems, r.stderr


def test_sim_notifies_ready_pings_the_watchdog_and_says_when_it_stops(tmp_path):
    """The real `lfd-daemon sim` under the environment systemd gives a Type=notify unit with
    WatchdogSec: READY=1 after the readiness line, WATCHDOG=1 from its loop at half the
    period, STOPPING=1 on SIGTERM."""
    import os
    import signal
    import socket
    import time

    from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint

    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify"))
    sock.settimeout(10.0)
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "400000"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        sim = SimProcess(listen=free_tcp_endpoint())
        sim.start()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k)
            else:
                os.environ[k] = v
    try:
        assert sock.recv(4096).startswith(b"READY=1\nSTATUS=listening on tcp/127.0.0.1:")
        t0 = time.monotonic()
        pings = []
        while time.monotonic() - t0 < 1.0:
            assert sock.recv(4096) == b"WATCHDOG=1"
            pings.append(time.monotonic() - t0)
        assert 4 <= len(pings) <= 7  # every 0.2 s
        os.killpg(sim.proc.pid, signal.SIGTERM)
        while (msg := sock.recv(4096)) == b"WATCHDOG=1":
            pass
        assert msg == b"STOPPING=1"
        assert sim.proc.wait(10) == 0
    finally:
        sim.stop()
        sock.close()
