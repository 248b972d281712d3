"""Faults on the live daemon, in this process (so threads can be counted): a stage that raises
after N frames, signals before the first frame and during shutdown, a voice thread still
spotting at stop, and the time from SIGTERM to the end, over ten sessions.

Frames come from a synthetic source and hands from a stand-in detector that finds none: the
faults are the shell's, and MediaPipe on real frames is `test_run.py`'s part. Zenoh and Rerun
are real (loopback port, a real run.rrd).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT
from lfd_daemon.contracts import EndedBy, Summary, from_json
from lfd_daemon.daemon import live
from lfd_daemon.messages import Frame, Intrinsics
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.session.runfiles import (
    LANDMARK_SPOOL,
    TRAJECTORY_COLUMNS,
    TRAJECTORY_HEADER,
    read_trajectory,
)
from lfd_daemon.sources.base import FrameSource

K = Intrinsics.from_fov(64, 48, 60.0)
SESSION_PREFIX = "lfd-daemon run: session "


class SynthSource(FrameSource):
    """`n` grey frames at `fps`, paced; `first_delay_s` before the first, `fail_at` raises."""

    kind = "images"
    intrinsics = K

    def __init__(self, n: int = 10_000, fps: float = 30.0, fail_at: int | None = None,
                 first_delay_s: float = 0.0) -> None:
        self.n, self.fps, self.fail_at, self.first_delay_s = n, fps, fail_at, first_delay_s
        self.raised_at: float | None = None

    def frames(self) -> Iterator[Frame]:
        time.sleep(self.first_delay_s)
        for i in range(self.n):
            if i == self.fail_at:
                self.raised_at = time.monotonic()
                raise OSError("camera unplugged")
            time.sleep(1.0 / self.fps)
            yield Frame(i, i / self.fps, np.full((48, 64, 3), 90, np.uint8), "rgb", None, K)


class NoHands:
    """Stands in for MediaPipe: finds no hand; `fail_at` raises on that call."""

    fail_at: int | None = None
    raised_at: float | None = None

    def __init__(self, cfg: object, **_: object) -> None:
        self.calls = 0

    def detect(self, rgb: np.ndarray) -> list:
        self.calls += 1
        if self.calls == NoHands.fail_at:
            NoHands.raised_at = time.monotonic()
            raise RuntimeError("detector fault")
        return []

    def __enter__(self) -> NoHands:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


@pytest.fixture
def daemon(tmp_path, monkeypatch):
    """`lfd-daemon run` in this process with `source` and the stand-in detector; returns a
    function (source, *argv) → (rc, stderr lines, session directory)."""
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.setattr(live, "open_detector", NoHands)
    NoHands.fail_at = NoHands.raised_at = None

    def run(source: FrameSource, capsys, *argv: str) -> tuple[int, list[str], Path | None]:
        monkeypatch.setattr(live, "open_source", lambda *a, **k: source)
        rc = main(["run", "--config", str(cfg), "--source", "synthetic", "--mode", "learn",
                   *argv])
        out, err = capsys.readouterr()
        sessions = [line[len(SESSION_PREFIX):].strip() for line in out.splitlines()
                    if line.startswith(SESSION_PREFIX)]
        runs = sorted((tmp_path / "runs").glob("*")) if (tmp_path / "runs").exists() else []
        assert len(runs) <= 1
        assert sessions == [str(r) for r in runs] or not sessions
        return rc, err.splitlines(), runs[0] if runs else None

    return run


def _check_files(out: Path, ended_by: EndedBy) -> Summary:
    """Every run file is there and parses, and they agree with each other."""
    assert (out / "trajectory.csv").read_text().splitlines()[0] == TRAJECTORY_HEADER
    traj = read_trajectory(out / "trajectory.csv")
    lm = np.load(out / "landmarks.npz")
    assert lm["t"].shape == (traj.shape[0],)
    summary = from_json(Summary, json.loads((out / "summary.json").read_text()))
    assert summary.ended_by == ended_by and summary.frames == traj.shape[0]
    assert json.loads((out / "segments.json").read_text()) == []
    assert (out / "voice.jsonl").read_text() == ""
    assert (out / "run.rrd").stat().st_size > 0
    assert not (out / LANDMARK_SPOOL).exists()
    return summary


def _stray_threads() -> list[str]:
    return [t.name for t in threading.enumerate()
            if t.name in ("frame-reader", "hands", "voice", "rerun-frames")
            or t.name.startswith("shutdown")]


def _error_lines(err: list[str]) -> list[str]:
    return [line for line in err if line.startswith("lfd-daemon: error:")]


@pytest.mark.parametrize("stage", ["hands", "camera"])
def test_a_stage_raising_after_n_frames_ends_the_session_with_exit_1(daemon, capsys, stage,
                                                                     figures):
    n = 12
    src = SynthSource(fail_at=n if stage == "camera" else None)
    if stage == "hands":
        NoHands.fail_at = n
    rc, err, out = daemon(src, capsys, "--voice", "none")
    t_end = time.monotonic()
    t0 = NoHands.raised_at if stage == "hands" else src.raised_at
    assert t0 is not None
    assert rc == 1
    lines = _error_lines(err)
    assert len(lines) == 1 and f"stage {stage} failed" in lines[0], err
    assert "Traceback" not in "\n".join(err)
    figures.record(f"run_fault_{stage}_exit", t_end - t0, "s", "<= 2")
    assert t_end - t0 <= 2.0
    summary = _check_files(out, EndedBy.ERROR)
    assert n - 3 <= summary.frames <= n
    assert not _stray_threads()


def test_sigterm_before_the_first_frame_is_exit_0_with_consistent_files(daemon, capsys):
    timer = threading.Timer(0.8, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()  # startup takes about 0.1 s here; the first frame comes at 2 s
    rc, err, out = daemon(SynthSource(first_delay_s=2.0), capsys, "--voice", "none")
    timer.join()
    assert rc == 0, err
    summary = _check_files(out, EndedBy.SIGNAL)
    assert summary.frames == 0
    assert not _stray_threads()


def test_sigterm_during_shutdown_is_exit_0_with_consistent_files(daemon, capsys, monkeypatch):
    """The source ends; while the session is being finished, SIGTERM comes (and is ignored)."""
    finish = live.LiveRun._finish

    def slow_finish(self: live.LiveRun) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.3)
        finish(self)

    monkeypatch.setattr(live.LiveRun, "_finish", slow_finish)
    rc, err, out = daemon(SynthSource(n=10), capsys, "--voice", "none")
    assert rc == 0, err
    summary = _check_files(out, EndedBy.END_OF_SOURCE)
    assert summary.frames == 10
    assert not _stray_threads()


def test_a_voice_thread_still_spotting_at_stop_is_stopped(daemon, capsys, tmp_path):
    """Two minutes of noise take pocketsphinx some seconds; a signal at 1 s stops it."""
    import wave

    from lfd_daemon.voice.dsp import FS_HZ

    wav = tmp_path / "noise.wav"
    pcm = (np.random.default_rng(5).normal(0, 2000, 120 * FS_HZ)).astype("<i2")
    with wave.open(str(wav), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(FS_HZ)
        w.writeframes(pcm.tobytes())
    spotting: list[bool] = []

    def kill() -> None:
        spotting.append(any(t.name == "voice" for t in threading.enumerate()))
        os.kill(os.getpid(), signal.SIGTERM)

    timer = threading.Timer(1.5, kill)
    timer.start()
    rc, err, out = daemon(SynthSource(), capsys, "--voice", str(wav))
    timer.join()
    assert rc == 0, err
    assert spotting == [True]  # the spotter was still at work when the signal came
    assert not _stray_threads(), threading.enumerate()


def test_shutdown_time_p95_over_ten_sessions(daemon, capsys, figures):
    """SIGTERM → `run` returns, ten times: each session runs 0.3 s, then is stopped."""
    times = []
    for _ in range(10):
        t_sig: list[float] = []

        def kill(t_sig: list[float] = t_sig) -> None:
            t_sig.append(time.monotonic())
            os.kill(os.getpid(), signal.SIGTERM)

        started = threading.Event()
        src = SynthSource()
        orig = src.frames

        def frames(orig=orig, started=started) -> Iterator[Frame]:
            for f in orig():
                started.set()
                yield f

        src.frames = frames  # type: ignore[method-assign]
        timer = threading.Thread(target=lambda started=started, kill=kill: (
            started.wait(10.0), time.sleep(0.3), kill()))
        timer.start()
        rc, err, out = daemon(src, capsys, "--voice", "none")
        times.append(time.monotonic() - t_sig[0])
        timer.join()
        assert rc == 0, err
        _check_files(out, EndedBy.SIGNAL)
        shutil.rmtree(out)  # one session directory at a time
    p95 = float(np.percentile(times, 95))
    figures.record("run_shutdown_sigterm_to_exit_p95", p95, "s", "<= 1")
    figures.record("run_shutdown_sigterm_to_exit_max", max(times), "s")
    assert p95 <= 1.0


def test_a_second_signal_exits_at_once_with_valid_files(tmp_path, figures):
    """A real `run` process on the demo recording: SIGTERM once skills.json exists, and a
    second one while the first is being handled."""
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    env = dict(os.environ, LFD_RUNS_DIR=str(tmp_path / "runs"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "lfd_daemon", "run", "--config", str(cfg), "--source",
         str(REPO_ROOT / "recordings" / "synth_demo"), "--mode", "learn"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    first_seen = threading.Event()

    def watch_stderr() -> None:  # drained throughout: a full pipe would stall the child
        for line in proc.stderr:
            if "stopping in order" in line:
                first_seen.set()

    threading.Thread(target=watch_stderr, daemon=True).start()
    try:
        line = proc.stdout.readline()
        assert line.startswith(SESSION_PREFIX), line
        out = Path(line[len(SESSION_PREFIX):].strip())
        deadline = time.monotonic() + 30.0
        while not (out / "skills.json").exists() and time.monotonic() < deadline:
            time.sleep(0.02)  # "release" at 5.3 s saves the skills
        assert (out / "skills.json").exists()
        proc.send_signal(signal.SIGTERM)
        assert first_seen.wait(5.0)  # the first one is being handled: flushing has begun
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(5.0)
        dt = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    figures.record("run_second_signal_exit", dt, "s", "<= 1")
    assert rc == 130 and dt <= 1.0
    assert (out / "trajectory.csv").read_text().splitlines()[0] == TRAJECTORY_HEADER
    traj = read_trajectory(out / "trajectory.csv")
    assert traj.shape[1] == TRAJECTORY_COLUMNS and traj.shape[0] > 60
    skills = json.loads((out / "skills.json").read_text())
    assert skills["skills"]["reach"]["count"] == 1


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024


@pytest.mark.soak
@pytest.mark.timeout(900)
def test_ten_minutes_in_real_time_keep_memory_flat(daemon, capsys, monkeypatch, figures):
    """The demo recording looped for 10 min at its 15 fps, real MediaPipe; RSS after the
    first minute against the end."""
    from lfd_daemon.config import load_config
    from lfd_daemon.perception.hands import HandDetector
    from lfd_daemon.sources import open_source

    monkeypatch.setattr(live, "open_detector", HandDetector)
    with open_source(str(REPO_ROOT / "recordings" / "synth_demo"),
                     load_config(None).camera) as src:
        recorded = list(src)
    period = recorded[1].t - recorded[0].t
    rss: dict[str, float] = {}

    class Looped(FrameSource):
        kind = "images"
        intrinsics = recorded[0].intrinsics

        def frames(self) -> Iterator[Frame]:
            t0 = time.monotonic()
            for i in range(int(600 / period)):
                f = recorded[i % len(recorded)]
                t = i * period
                time.sleep(max(t0 + t - time.monotonic(), 0.0))
                if "start" not in rss and t >= 60:
                    rss["start"] = _rss_mb()
                yield Frame(i, t, f.color, f.color_order, f.depth, f.intrinsics)
            rss["end"] = _rss_mb()

    rc, err, out = daemon(Looped(), capsys, "--voice", "none")
    assert rc == 0, err
    growth = rss["end"] - rss["start"]
    figures.record("run_soak_rss_growth", growth, "MB", "<= 20")
    assert growth <= 20.0
