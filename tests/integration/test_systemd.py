"""The systemd units: `systemd-analyze verify` accepts them, they run as a dedicated user with
restart on failure, and their command lines parse with the real CLI."""

from __future__ import annotations

import configparser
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


def test_sysusers_declares_the_user():
    lines = [ln.split() for ln in (REPO_ROOT / "systemd" / "lfd-daemon.sysusers.conf")
             .read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0][:3] == ["u", "lfd", "-"]


def test_systemd_analyze_verify(tmp_path):
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (no systemd on this machine)")
    # verify checks that ExecStart exists: point it at this checkout's console script
    script = Path(sys.executable).parent / "lfd-daemon"
    if not script.is_file():
        pytest.skip(f"{script} not installed (pip install -e .)")
    paths = []
    for name in UNITS:
        text = (REPO_ROOT / "systemd" / name).read_text().replace(INSTALLED, str(script))
        (tmp_path / name).write_text(text)
        paths.append(str(tmp_path / name))
    r = subprocess.run([tool, "verify", *paths], capture_output=True, text=True, timeout=60)
    # verify exits 0 on settings it ignores; it says so on stderr, which must stay empty
    problems = [ln for ln in r.stderr.splitlines() if str(tmp_path) in ln or "lfd" in ln]
    assert r.returncode == 0 and not problems, r.stderr
