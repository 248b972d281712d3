"""A full disk (issue 12.3): `--out` or the runs directory on a 2 MB tmpfs. One line naming
the file and the errno, exit 1, no traceback, and the files left consistent. Needs root
(mount); skipped with the reason otherwise."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from lfd_daemon.config import REPO_ROOT
from lfd_daemon.session.runfiles import TRAJECTORY_COLUMNS

DEMO = REPO_ROOT / "recordings" / "synth_demo"


def _lfd(*argv, env=None):
    r = subprocess.run([sys.executable, "-m", "lfd_daemon", *argv], capture_output=True,
                       text=True, timeout=240, env=env)
    ours = [ln for ln in r.stderr.splitlines() if ln.startswith("lfd-daemon")]
    return r.returncode, ours, r.stderr


def test_process_on_a_full_disk_is_one_line_and_leaves_nothing(tiny_disk):
    out = tiny_disk / "o"
    rc, ours, err = _lfd("process", "--source", str(DEMO), "--out", str(out))
    assert rc == 1, err
    assert "Traceback" not in err
    assert len(ours) == 1, ours
    assert ours[0].startswith("lfd-daemon: error: ") and str(tiny_disk) in ours[0]
    assert "No space left on device (errno 28 ENOSPC)" in ours[0]
    assert os.listdir(tiny_disk) == ["ballast"]  # the staged run went with the error


def test_run_on_a_full_disk_keeps_what_was_flushed(tiny_disk, tmp_path):
    env = dict(os.environ, LFD_RUNS_DIR=str(tiny_disk / "runs"))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[paths]\nmin_free_mb = 0\n")  # no watch: the disk runs full
    rc, ours, err = _lfd("run", "--config", str(cfg), "--source", str(DEMO), "--mode", "learn",
                         env=env)
    assert rc == 1, err
    assert "Traceback" not in err
    assert len(ours) == 1 and ours[0].startswith("lfd-daemon: error: stage "), ours
    assert "No space left on device (errno 28 ENOSPC)" in ours[0], ours
    (session,) = (tiny_disk / "runs").iterdir()  # and nothing else
    names = os.listdir(session)
    assert not [n for n in names if n.endswith(".tmp")], names  # nothing half-renamed
    if "summary.json" in names:
        json.loads((session / "summary.json").read_text())
    lines = (session / "trajectory.csv").read_text().splitlines()
    for line in lines[1:-1]:  # every complete row parses; the last may be cut by the disk
        assert len([float(v) for v in line.split(",")]) == TRAJECTORY_COLUMNS


def test_run_applies_retention_at_start(tmp_path):
    """keep_sessions = 2: the two oldest of three old sessions go, a non-session stays."""
    import cv2
    import numpy as np

    from lfd_daemon.robot.process import free_tcp_endpoint

    from .daemon_run import Daemon

    runs = tmp_path / "runs"
    old = ["20261201T000000Z-aaaaaa", "20261202T000000Z-bbbbbb", "20261203T000000Z-cccccc"]
    for n in old:
        (runs / n).mkdir(parents=True)
        (runs / n / "run.rrd").write_bytes(bytes(1000))
    (runs / "notes").mkdir()
    (tmp_path / "imgs" / "rgb").mkdir(parents=True)
    for i in range(5):
        cv2.imwrite(str(tmp_path / "imgs" / "rgb" / f"{i}.png"), np.zeros((120, 160, 3), np.uint8))
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n'
                   "[paths]\nkeep_sessions = 2\n")
    d = Daemon(tmp_path, cfg, "--source", f"images:{tmp_path / 'imgs'}", "--voice", "none",
               "--mode", "learn")
    out = d.session()
    rc, err = d.wait()
    assert rc == 0, err
    assert sorted(p.name for p in runs.iterdir()) == sorted([old[2], out.name, "notes"])


def test_run_stops_cleanly_below_min_free(tiny_disk, tmp_path):
    """256 kB ballast removed for 1.2 MB free; min_free_mb = 0.6: `run` stops before the disk
    is full, with every file written and exit 0."""
    from .daemon_run import check_files

    (tiny_disk / "ballast").write_bytes(bytes(2048 * 1024 - 1200 * 1024))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[paths]\nmin_free_mb = 0.6\n")
    env = dict(os.environ, LFD_RUNS_DIR=str(tiny_disk / "runs"))
    r = subprocess.run([sys.executable, "-m", "lfd_daemon", "run", "--config", str(cfg),
                        "--source", str(DEMO), "--mode", "learn"], capture_output=True,
                       text=True, timeout=240, env=env)
    assert r.returncode == 0, r.stderr
    assert "below paths.min_free_mb = 0.6: stopping" in r.stderr
    (session,) = (tiny_disk / "runs").iterdir()
    traj, summary = check_files(session)
    assert summary["ended_by"] == "low disk space"
    assert 0 < traj.shape[0] < 97


@pytest.mark.parametrize("name", ["bundle", "rec.db3"])
def test_synth_and_record_on_a_full_disk_leave_nothing(tiny_disk, shared, tmp_path, name):
    """All or nothing (issue 12.4): what `synth` and `record` stage goes with the error, with
    one line naming the file. The writers of OpenCV and pyrealsense2 drop frames they cannot
    write without a word; a recording without audio had nothing else left to fail on."""
    photo = shared / "photos" / "11k_f_palmar_open.jpg"
    silent = tmp_path / "silent"  # the demo without its audio and transcript
    shutil.copytree(DEMO, silent, ignore=shutil.ignore_patterns("audio.wav", "transcript.csv"))
    for argv in (["synth", "--photo", str(photo), "--duration", "3", "--no-audio"],
                 ["record", "--source", str(DEMO)], ["record", "--source", str(silent)]):
        rc, ours, err = _lfd(*argv, "--out", str(tiny_disk / name))
        assert rc in (1, 2), (argv, err)
        assert "Traceback" not in err and len(ours) == 1, err
        assert "No space left on device" in ours[0] and str(tiny_disk / name) in ours[0], ours
        assert os.listdir(tiny_disk) == ["ballast"], argv


def test_report_on_a_full_disk_leaves_only_whole_pictures(tiny_disk, tmp_path):
    """Each PNG goes through a temporary file, so what is left is whole and the line names the
    picture the disk stopped (before: "No space left on device (errno 28 ENOSPC)" alone)."""
    run = tmp_path / "run"
    rc, _, err = _lfd("process", "--source", str(DEMO), "--out", str(run))
    assert rc == 0, err
    (run / "run.rrd").unlink()  # not read by report, and too big for the tiny disk
    (tiny_disk / "ballast").unlink()
    shutil.copytree(run, tiny_disk / "run")
    free = shutil.disk_usage(tiny_disk).free  # leave ~100 kB for the figures (~300 kB)
    (tiny_disk / "ballast").write_bytes(bytes(max(free - 100 * 1024, 0)))
    rc, ours, err = _lfd("report", str(tiny_disk / "run"))
    assert rc == 1, err
    assert len(ours) == 1 and str(tiny_disk / "run") in ours[0], err
    assert ".png: No space left on device (errno 28 ENOSPC)" in ours[0], ours
    names = os.listdir(tiny_disk / "run")
    assert not [n for n in names if n.endswith(".tmp")], names
    for png in (tiny_disk / "run").glob("*.png"):  # each whole: ends with its IEND chunk
        assert png.read_bytes()[-8:-4] == b"IEND", png.name


def test_synth_on_a_full_disk_is_one_line_with_the_errno_and_leaves_nothing(tiny_disk, shared):
    """It was exit 2 ("cannot write …: No space left on device"): a full disk is not bad
    input, and the line now carries the errno like every other command's."""
    out = tiny_disk / "s"
    rc, ours, err = _lfd("synth", "--photo", str(shared / "photos" / "11k_m_palmar_open.jpg"),
                         "--out", str(out), "--duration", "3")
    assert rc == 1, err
    assert len(ours) == 1 and str(out) in ours[0], ours
    assert "No space left on device (errno 28 ENOSPC)" in ours[0], ours
    assert os.listdir(tiny_disk) == ["ballast"]  # the staged bundle went with the error


def _fsize_limit(n_bytes: int):
    import resource

    def limit() -> None:  # Python ignores SIGXFSZ: a write past it fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, n_bytes))
    return limit


RRD_ONLY_LIMIT = 400_000  # the demo's run.rrd takes ~720 kB, every other run file < 250 kB


@pytest.mark.parametrize("command", ["process", "run", "execute"])
def test_a_run_rrd_that_alone_cannot_be_written_is_an_error(tmp_path, skills, command):
    """Rerun's file sink prints its write error and carries on: with only run.rrd too big for
    the disk (here a file size limit, so no root is needed), `process`, `run` and `execute`
    exited 0 with a cut-off run.rrd."""
    out = tmp_path / "out"
    argv = {"process": ["process", "--source", str(DEMO), "--out", str(out)],
            "run": ["run", "--source", str(DEMO), "--mode", "learn"],
            "execute": ["execute", str(skills), "--pick", "0.5,-0.1,0.02", "--place",
                        "0.45,0.15,0.02", "--fast", "--out", str(out)]}[command]
    limit = RRD_ONLY_LIMIT if command != "execute" else 200_000  # its run.rrd ~1.8 MB
    r = subprocess.run([sys.executable, "-m", "lfd_daemon", *argv], capture_output=True,
                       text=True, timeout=240, preexec_fn=_fsize_limit(limit),
                       env=dict(os.environ, LFD_RUNS_DIR=str(tmp_path / "runs")))
    ours = [ln for ln in r.stderr.splitlines() if ln.startswith("lfd-daemon: error")]
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert len(ours) == 1 and "run.rrd: Input/output error: Rerun wrote it whole only up to " \
        "byte" in ours[0] and ".partial" not in ours[0], ours
    if command == "run":  # the session keeps what it flushed; the rest of it is whole
        (session,) = (tmp_path / "runs").iterdir()
        assert json.loads((session / "summary.json").read_text())["frames"] == 97
    else:  # all or nothing
        assert os.listdir(tmp_path) == []


def test_run_stops_when_its_run_rrd_stops_growing(tmp_path):
    """Rerun's writer gave up ~1 s into a 20 s session (the file size limit) and `run` went
    on to the end, learning of it only then. Its health goes into run.rrd every second, so a
    file that stops growing for 10 s is reported as the session's error, and it stops."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    (tmp_path / "imgs" / "rgb").mkdir(parents=True)
    for i in range(300):  # 20 s at 15 fps; noise makes the run.rrd grow fast
        cv2.imwrite(str(tmp_path / "imgs" / "rgb" / f"{i:04d}.png"),
                    (rng.random((120, 160, 3)) * 255).astype(np.uint8))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[camera]\nfps = 15.0\n")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "lfd_daemon", "run", "--config", str(cfg),
                        "--source", f"images:{tmp_path / 'imgs'}", "--voice", "none",
                        "--mode", "learn"], capture_output=True, text=True, timeout=120,
                       preexec_fn=_fsize_limit(150_000),
                       env=dict(os.environ, LFD_RUNS_DIR=str(tmp_path / "runs")))
    took_s = time.monotonic() - t0
    ours = [ln for ln in r.stderr.splitlines() if ln.startswith("lfd-daemon: error")]
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert len(ours) == 1 and "run.rrd: Input/output error: not grown for 10 s" in ours[0], ours
    assert took_s < 18.0  # stopped, not played to the end
    (session,) = (tmp_path / "runs").iterdir()
    summary = json.loads((session / "summary.json").read_text())
    assert summary["ended_by"] == "error" and 0 < summary["frames"] < 300
