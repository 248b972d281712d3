"""`lfd-daemon process`: one recording through the whole pipeline, as fast as it goes.

Frames are decoded in a reader thread (bounded queue, so nothing is dropped and memory stays
flat) while MediaPipe and the pure stages run here; every stage is timed per frame.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import shutil
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.logging_rerun.logger import RunLogger, open_recording
from lfd_daemon.messages import Frame, Intrinsics, VoiceEvent
from lfd_daemon.perception.hands import HandDetector, load_hand_template
from lfd_daemon.pipeline.learn import TaskLearner
from lfd_daemon.pipeline.runfiles import LandmarkLog, TrajectoryWriter
from lfd_daemon.pipeline.track import HandTrack
from lfd_daemon.queues import put_unless_stopped
from lfd_daemon.sources import FrameSource, open_source

_END = object()
log = logging.getLogger(__name__)


@dataclass
class StageTimes:
    """Per-frame wall time of each stage, in ms."""

    ms: dict[str, list[float]] = field(default_factory=dict)

    def add(self, stage: str, dt_s: float) -> None:
        self.ms.setdefault(stage, []).append(dt_s * 1e3)

    def summary(self) -> dict[str, dict[str, float]]:
        return {k: {"p50_ms": float(np.percentile(v, 50)), "p99_ms": float(np.percentile(v, 99))}
                for k, v in self.ms.items() if v}


def _prefetch(frames: Iterator[Frame], depth: int = 4) -> Iterator[Frame]:
    """Decode in a thread; re-raise its error here so a corrupt file fails cleanly."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def reader() -> None:
        try:
            for f in frames:
                if not put_unless_stopped(q, f, stop):
                    return
            q.put(_END)
        except BaseException as e:  # handed to the consumer
            q.put(e)

    th = threading.Thread(target=reader, name="frame-reader", daemon=True)
    th.start()
    try:
        while True:
            item = q.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        th.join(timeout=5.0)  # out of the source's generator before the source closes


class _Progress:
    def __init__(self, total: int | None) -> None:
        self.total = total
        self.on = sys.stderr.isatty()
        self.t0 = time.monotonic()

    def update(self, n: int) -> None:
        if not self.on or n % 5:
            return
        rate = n / max(time.monotonic() - self.t0, 1e-9)
        if self.total:
            filled = int(30 * n / self.total)
            bar = "#" * filled + "-" * (30 - filled)
            sys.stderr.write(f"\r[{bar}] {n}/{self.total} frames, {rate:.1f} fps")
        else:
            sys.stderr.write(f"\r{n} frames, {rate:.1f} fps")
        sys.stderr.flush()

    def done(self) -> None:
        if self.on:
            sys.stderr.write("\n")


def _voice_events(voice: str | None, cfg: Config, src: FrameSource) -> list[VoiceEvent]:
    """All keyword events of the recording, in the order a live run would emit them.

    `voice` None means the recording's own audio (else its transcript, else nothing).
    """
    from lfd_daemon.voice.stream import open_voice

    if voice is not None and voice.split(":")[0] == "mic":
        raise InputError("process reads recordings: --voice takes a .wav, a transcript or none "
                         "(a live microphone is for `run`)")
    with open_voice(voice, cfg, src.audio_path, src.transcript_path, src.audio_offset_s) as vs:
        events = list(vs)
    return sorted(events, key=lambda e: e.t_end)


def _clear_previous_run(out: Path) -> None:
    """A run directory holds one run: files a new run might not write must not survive."""
    for name in ("summary.json", "segments.json", "voice.jsonl", "skills.json"):
        (out / name).unlink(missing_ok=True)
    if (out / "demos").is_dir():
        shutil.rmtree(out / "demos")


def accuracy_against_truth(truth_path: Path | None, out: Path, point: str) -> dict | None:
    """The filtered tip against the recording's ground truth, when it has one (of this point)."""
    if truth_path is None:
        return None
    from lfd_daemon.pipeline.accuracy import tip_accuracy
    from lfd_daemon.pipeline.runfiles import read_trajectory
    from lfd_daemon.synth.truth import load_truth

    try:  # the run files are written by now: a bad truth file costs only these figures
        truth = load_truth(truth_path)
        if truth.meta.get("tracked_point", "index_tip") != point:
            log.info("%s holds the truth of another tracked point than %s", truth_path, point)
            return None
        traj = read_trajectory(out / "trajectory.csv")
        return tip_accuracy(traj[:, 0], traj[:, 1:4], traj[:, 7] == 1, truth.t, truth.tip_xyz,
                            truth.hand_visible)
    except (ValueError, InputError) as e:
        log.warning("%s: no accuracy figures (%s)", truth_path, e)
        return None


def process(
    cfg: Config, source: str, out: Path, *, intrinsics: Intrinsics | None = None,
    fps: float | None = None, max_depth_m: float | None = None, voice: str | None = None,
) -> dict:
    """Run one recording; write the run files into `out`; return the summary."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create output directory {out}: {e.strerror}") from None
    T_base_cam = np.asarray(cfg.calibration.T_base_camera, dtype=np.float64)
    times = StageTimes()
    track = HandTrack(cfg, load_hand_template(cfg.tracking))
    landmarks = LandmarkLog()
    n = n_valid = n_detected = 0
    tip_depths: list[float] = []
    t_wall = time.monotonic()
    with contextlib.ExitStack() as stack:
        src = stack.enter_context(open_source(source, cfg.camera, intrinsics=intrinsics,
                                              fps=fps, max_depth_m=max_depth_m))
        events = _voice_events(voice, cfg, src)  # checked before MediaPipe loads
        detector = stack.enter_context(HandDetector(cfg.tracking))
        _clear_previous_run(out)  # only once the inputs are known to be good
        rec = open_recording(out / "run.rrd")
        logger = RunLogger(rec, cfg.rerun)
        logger.log_static(T_base_cam)
        traj = TrajectoryWriter(out / "trajectory.csv")
        learner = TaskLearner(cfg, out, logger, T_base_cam)
        progress = _Progress(src.n_frames)
        next_event = 0
        try:
            t_prev = time.perf_counter()
            for frame in _prefetch(iter(src)):
                t0 = time.perf_counter()
                times.add("read", t0 - t_prev)
                hands = detector.detect(frame.rgb())
                t1 = time.perf_counter()
                obs, state = track.step(frame.index, frame.t, hands, frame.depth,
                                        frame.intrinsics)
                t2 = time.perf_counter()
                raw_tip = track.point(obs.xyz)
                logger.log_frame(frame, obs, state, raw_tip)
                traj.write(state)
                landmarks.add(obs)
                t3 = time.perf_counter()
                # a word reaches the segmenter once it has been spoken, as it would live
                while next_event < len(events) and events[next_event].t_end <= frame.t:
                    learner.on_voice(events[next_event])
                    next_event += 1
                learner.on_state(state)
                t4 = time.perf_counter()
                times.add("hands", t1 - t0)
                times.add("track", t2 - t1)
                times.add("log", t3 - t2)
                times.add("learn", t4 - t3)
                n += 1
                n_detected += obs.detected
                n_valid += state.valid
                if state.valid:
                    tip_depths.append(float(state.pos[2]))
                progress.update(n)
                t_prev = time.perf_counter()
            for ev in events[next_event:]:
                learner.on_voice(ev)
            learned = learner.finish()
        finally:
            progress.done()
            learner.close()
            traj.close()
            landmarks.save(out / "landmarks.npz")
            rec.flush()
    if n == 0:
        raise InputError(f"{source}: no frames")
    summary = {
        "source": source,
        "frames": n,
        "detection_rate": n_detected / n,
        "valid_rate": n_valid / n,
        "depth_sources": landmarks.source_counts(),
        "tracked_point": cfg.tracking.point,
        "tip_depth_m": ({"min": min(tip_depths), "max": max(tip_depths),
                         "median": float(np.median(tip_depths))} if tip_depths else None),
        **learned,
        "accuracy": accuracy_against_truth(src.truth_path, out, cfg.tracking.point),
        "latency": times.summary(),
        "drops": 0,
        "wall_s": time.monotonic() - t_wall,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary
