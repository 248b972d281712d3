"""SIGTERM and kill -9 of the commands that do not stop on their own. SIGTERM unwinds like
Ctrl-C: exit 130, no staging directory, and the sim `execute` started is stopped (before,
Python's default ended the process at once and left both). kill -9 cannot be unwound, but
the sim goes with its parent all the same (the kernel's parent-death signal), and what it
left is swept by the next run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lfd_daemon import files
from lfd_daemon.config import REPO_ROOT

from .daemon_run import sigint_not_ignored

DEMO = REPO_ROOT / "recordings" / "synth_demo"
pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="prctl and /proc: Linux")


def _sims(pid: int) -> list[int]:
    """`pid`'s children that are `lfd-daemon sim` (not a passing `ldconfig` or the like)."""
    out = []
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        except FileNotFoundError:
            continue
        if b"lfd_daemon" in argv and b"sim" in argv:
            out.append(int(child))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _execute(skills: Path, out: Path) -> tuple[subprocess.Popen, int]:
    """A paced `execute` that starts its own sim; returns once the sim is up and moving."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "lfd_daemon", "execute", str(skills), "--pick", "0.5,-0.1,0.02",
         "--place", "0.45,0.15,0.02", "--out", str(out)], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not _sims(proc.pid):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    (sim,) = _sims(proc.pid)
    time.sleep(3.0)  # ready, and the plan streaming
    assert proc.poll() is None
    return proc, sim


def test_sigterm_of_execute_stops_its_sim_and_leaves_nothing(skills, tmp_path):
    proc, sim = _execute(skills, tmp_path / "out")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert not _alive(sim)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no out, no .out.*.partial


def test_kill_9_of_execute_takes_its_sim_along(skills, tmp_path):
    proc, sim = _execute(skills, tmp_path / "out")
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 10
    while _alive(sim) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(sim), "the sim outlived the execute that started it"


def test_sigterm_of_process_leaves_no_staging_directory(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "lfd_daemon", "process", "--source",
                             str(DEMO), "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):  # mid-run
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_what_a_kill_9_of_process_left_goes_with_the_next_run(tmp_path):
    """kill -9 runs no cleanup: its staging directory (a whole run.rrd) stayed for ever."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "lfd_daemon", "process", "--source", str(DEMO), "--out",
           str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):  # mid-run
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    proc.kill()
    proc.communicate(timeout=30)
    (left,) = tmp_path.iterdir()
    assert left.name.endswith(".partial")
    old = time.time() - 2 * files.STALE_S  # as after a minute: a writer just starting is
    os.utime(left, (old, old))             # not yet locked, so a young one is kept
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_ctrl_c_of_demo_during_its_execution_stops_it(tmp_path):
    """It was held until the execution's end (exit 0): the daemon's StopSignals still owned
    the signal and the execution never asked it."""
    out = tmp_path / "demo"
    proc = subprocess.Popen([sys.executable, "-m", "lfd_daemon", "demo", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (out.is_dir() and any(p.name.startswith(".execute.") for p in out.iterdir())):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    (sim,) = _sims(proc.pid)
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert time.monotonic() - t0 < 5.0  # the plan had about 10 s left
    assert not _alive(sim)
    assert [p.name for p in out.iterdir() if "execute" in p.name] == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
def test_a_signal_while_the_commands_load_is_exit_130_without_a_traceback(sig):
    """The parser imports every command module (0.3 s, numpy among them). A Ctrl-C there
    printed a KeyboardInterrupt traceback. The signal is sent once numpy's core library is
    mapped, which is inside that import."""
    with sigint_not_ignored():
        proc = subprocess.Popen([sys.executable, "-m", "lfd_daemon", "rollout", "--help"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while "_multiarray_umath" not in Path(f"/proc/{proc.pid}/maps").read_text():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.002)
    proc.send_signal(sig)
    err = proc.communicate(timeout=30)[1]
    assert "Traceback" not in err, err
    assert proc.returncode == 130, err
