"""One live session of `lfd-daemon run`: source → hands → track → learn/teleop, files streamed.

Threads: the camera reader and MediaPipe (`workers.Perception`, latest-wins between them),
Rerun frame logging with its image encoding (`workers.LatestWorker`: drops and counts, never
blocks), keyword spotting (`VoiceStream.start_thread`), Zenoh's own; this loop does the cheap
pure stages in order. A keyword reaches the segmenter and the gripper once the frames have caught
up with its end (its `t_end` ≤ the frame's time), as it would have been heard live; a file
is spotted faster than real time, so its events wait here until then.

The session directory gets trajectory.csv row by row, voice.jsonl line by line,
segments.json per segment and skills.json per release (TaskLearner), run.rrd as it goes,
and landmarks.npz (spooled to disk meanwhile, so memory stays flat) and summary.json at the
end, which a stop request also reaches.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import queue
import threading
import time
import uuid
from collections import deque
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import rerun as rr

from lfd_daemon import sdnotify
from lfd_daemon.config import Config, expand
from lfd_daemon.daemon.node import DaemonNode
from lfd_daemon.daemon.sinks import SinkSpec, open_sinks
from lfd_daemon.daemon.spool import SpooledLandmarks
from lfd_daemon.daemon.workers import Detected, End, LatestWorker, Perception
from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.logging_rerun import paths
from lfd_daemon.logging_rerun.logger import RunLogger
from lfd_daemon.messages import HandState, VoiceEvent
from lfd_daemon.perception.hands import HandDetector, load_hand_template
from lfd_daemon.pipeline.learn import TaskLearner
from lfd_daemon.pipeline.runfiles import TrajectoryWriter
from lfd_daemon.pipeline.track import HandTrack
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.skills.store import task_to_dict
from lfd_daemon.sources import open_source
from lfd_daemon.sources.base import LIVE_KINDS
from lfd_daemon.teleop import Gripper, TeleopMapper
from lfd_daemon.transport.keys import Keys
from lfd_daemon.voice.stream import open_voice, parse_spec

log = logging.getLogger(__name__)

MODES = ("teleop", "learn", "both")
HEALTH_PERIOD_S = 1.0
SIM_WAIT_S = 5.0
VOICE_DRAIN_S = 10.0  # at the end of a recording, wait this long for the spotter to finish
LATENCY_WINDOW = 3000  # per-stage samples kept for the percentiles (memory stays flat)


@dataclass(frozen=True)
class RunOptions:
    source: str
    voice: str | None = None
    mode: str = "both"
    sink: SinkSpec = SinkSpec()
    max_depth_m: float | None = None


def session_dir(runs_dir: Path, now: datetime) -> Path:
    """`<runs_dir>/<UTC timestamp>-<short id>`: sorted by start, unique across restarts."""
    return runs_dir / f"{now.astimezone(UTC):%Y%m%dT%H%M%SZ}-{uuid.uuid4().hex[:6]}"


class Latencies:
    """The latest `LATENCY_WINDOW` wall times per stage (ms), for p50/p99."""

    def __init__(self) -> None:
        self.ms: dict[str, deque[float]] = {}

    def add(self, stage: str, dt_s: float) -> None:
        self.ms.setdefault(stage, deque(maxlen=LATENCY_WINDOW)).append(dt_s * 1e3)

    def summary(self) -> dict[str, dict[str, float]]:
        return {k: {"p50_ms": float(np.percentile(v, 50)), "p99_ms": float(np.percentile(v, 99))}
                for k, v in self.ms.items() if v}


def _voice_record(ev: VoiceEvent) -> dict[str, Any]:
    return {"word": ev.word, "t_start": ev.t_start, "t_end": ev.t_end, "t": ev.t,
            "conf": ev.conf, "engine": ev.engine}


def _check_clocks(source_kind: str, voice: str | None) -> None:
    """A live camera and a microphone share time.monotonic(); a recording and its audio or
    transcript share the recording's clock; the two pairings cannot be mixed."""
    mic = voice is not None and parse_spec(voice).kind == "mic"
    live = source_kind in LIVE_KINDS
    if mic and not live:
        raise InputError("--voice mic goes with a live camera (webcam, realsense); a "
                         "recording takes a .wav, a transcript or none")
    if live and voice is not None and parse_spec(voice).kind in ("wav", "transcript"):
        raise InputError("a live camera takes --voice mic[:DEVICE] or none: a file's times "
                         "are not on the camera's clock")


class LiveRun:
    """Open everything, run until the source ends or `stop` is set, flush; the summary."""

    def __init__(self, cfg: Config, opts: RunOptions, keys: Keys, stop: threading.Event) -> None:
        if opts.mode not in MODES:
            raise InputError(f"--mode {opts.mode!r}: expected one of {', '.join(MODES)}")
        self.cfg, self.opts, self.keys, self.stop = cfg, opts, keys, stop
        self.teleop = opts.mode in ("teleop", "both")
        self.learn = opts.mode in ("learn", "both")
        self.T = np.asarray(cfg.calibration.T_base_camera, dtype=np.float64)
        self.times = Latencies()
        self.track = HandTrack(cfg, load_hand_template(cfg.tracking))
        self.mapper = TeleopMapper(self.T, np.asarray(cfg.robot.gripper_down_quat_wxyz, float))
        self.gripper = Gripper(open_m=cfg.robot.gripper_max_width_m)
        self.width = math.nan  # unchanged until the first keyword
        self.seq = 0
        self.voice_q: queue.Queue[VoiceEvent | BaseException] = queue.Queue()
        self.pending: list[VoiceEvent] = []
        self.n_voice = 0
        self.frames = self.detected = self.valid = 0
        self.t_frame = 0.0  # run time of the newest frame
        self.lost_frames = 0  # teleop: frames without a track, so without a target
        self._n_segments = 0
        self._skill_counts: dict[str, int] = {}
        self.out: Path | None = None

    def run(self, on_started: Any = None) -> dict[str, Any]:
        cfg, opts = self.cfg, self.opts
        with contextlib.ExitStack() as stack:
            src = stack.enter_context(open_source(opts.source, cfg.camera, realtime=True,
                                                  max_depth_m=opts.max_depth_m))
            _check_clocks(src.kind, opts.voice)
            self.live_source = src.kind in LIVE_KINDS
            vs = stack.enter_context(open_voice(opts.voice, cfg, src.audio_path,
                                                src.transcript_path, src.audio_offset_s))
            detector = stack.enter_context(HandDetector(cfg.tracking))
            out = self.out = session_dir(expand(cfg.paths.runs_dir), datetime.now(UTC))
            try:
                out.mkdir(parents=True)
            except OSError as e:
                raise InputError(f"cannot create the session directory {out}: "
                                 f"{e.strerror}") from None
            self.node = node = DaemonNode(cfg.zenoh, self.keys, teleop=self.teleop)
            stack.callback(node.close)
            if self.teleop:
                node.wait_for_sim(SIM_WAIT_S)
            self.rec = open_sinks(out / "run.rrd", opts.sink)
            self.logger = RunLogger(self.rec, cfg.rerun)
            self.logger.log_static(self.T)
            self.log_worker: LatestWorker[tuple] = LatestWorker(
                lambda item: self.logger.log_frame(*item), "rerun-frames")
            self.traj = TrajectoryWriter(out / "trajectory.csv")
            self.landmarks = SpooledLandmarks(out / ".landmarks.spool")
            self.learner = TaskLearner(cfg, out, self.logger, self.T) if self.learn else None
            self._voice_file: TextIO | None = (
                None if self.learn else open(out / "voice.jsonl", "w", buffering=1))  # noqa: SIM115
            self.t_start = time.monotonic()
            vthread = vs.start_thread(self.voice_q.put, self.voice_q.put)
            perception = Perception(iter(src), detector).start()
            log.info("session %s: %s, voice %s, mode %s", out, opts.source, vs.description,
                     opts.mode)
            if on_started is not None:
                on_started(out)
            ended_by = "signal"
            error: BaseException | None = None
            try:
                ended_by, error = self._loop(perception)
                if ended_by == "end of source" and not self.live_source:  # a mic never ends
                    vthread.join(VOICE_DRAIN_S)
                    self._release_voice(math.inf)
            except Exception as e:  # flushed below, then raised
                ended_by, error = "error", e
            finally:
                perception.stop()
                summary = self._finish(ended_by, perception)
            if error is not None:
                raise error
            return summary

    def _loop(self, perception: Perception) -> tuple[str, BaseException | None]:
        t_health = time.monotonic()
        watchdog = sdnotify.Watchdog()  # systemd's WatchdogSec: pinged by this loop only
        while not self.stop.is_set():
            watchdog.tick(time.monotonic())
            try:
                item = perception.results.get(timeout=0.1)
            except queue.Empty:
                item = None
            if isinstance(item, End):
                return ("end of source" if item.error is None else "error"), item.error
            if item is not None:
                self._frame(item)
            now = time.monotonic()
            if now - t_health >= HEALTH_PERIOD_S:
                self._health(perception, now)
                t_health = now
        return "signal", None

    def _frame(self, d: Detected) -> None:
        frame = d.frame
        t0 = time.monotonic()
        obs, state = self.track.step(frame.index, frame.t, d.hands, frame.depth,
                                     frame.intrinsics)
        t1 = time.monotonic()
        if self.log_worker.error is not None:
            raise self.log_worker.error
        self.log_worker.put((frame, obs, state, self.track.point(obs.xyz)))
        self.traj.write(state)
        self.landmarks.add(obs)
        t2 = time.monotonic()
        self._release_voice(frame.t)
        if self.learner is not None:
            self.learner.on_state(state)
            self._publish_learned()
        t3 = time.monotonic()
        if self.teleop:
            self._send(state)
        t4 = time.monotonic()
        stages = [("hands", d.detect_s), ("track", t1 - t0), ("log", t2 - t1),
                  ("frame_age", t4 - d.t_recv)]
        if self.learn:
            stages.append(("learn", t3 - t2))
        if self.teleop:
            stages.append(("teleop", t4 - t3))
        for stage, dt in stages:
            self.times.add(stage, dt)
        self.frames += 1
        self.t_frame = frame.t
        self.detected += obs.detected
        self.valid += state.valid

    def _release_voice(self, t: float) -> None:
        """Take what the spotter found; hand on the events whose word has ended by `t`."""
        while True:
            try:
                item = self.voice_q.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, BaseException):
                raise item
            self.pending.append(item)
        self.pending.sort(key=lambda e: e.t_end)
        while self.pending and self.pending[0].t_end <= t:
            self._voice(self.pending.pop(0))

    def _voice(self, ev: VoiceEvent) -> None:
        self.n_voice += 1
        self.node.event("voice", _voice_record(ev))  # before the segments it causes
        if self.learner is not None:
            self.learner.on_voice(ev)
            self._publish_learned()
        else:
            assert self._voice_file is not None
            self._voice_file.write(json.dumps(_voice_record(ev)) + "\n")
            self.logger.log_voice(ev)
        self.width = self.gripper.after(ev.word, self.width)

    def _publish_learned(self) -> None:
        """New segments and changed skills → events; the skills queryable's new snapshot."""
        learner = self.learner
        assert learner is not None
        for seg in learner.segments[self._n_segments:]:
            self.node.event("segment", segment_record(seg))
        self._n_segments = len(learner.segments)
        counts = {n: s.count for n, s in learner.task.skills.items() if s.count}
        if counts == self._skill_counts:
            return
        skills = task_to_dict(learner.task)["skills"]
        self.node.set_skills({n: d for n, d in skills.items() if d["count"]})
        for name, count in counts.items():
            if self._skill_counts.get(name) != count:
                self.node.event("skill", {"name": name, "count": count})
        self._skill_counts = counts

    def _send(self, state: HandState) -> None:
        link = self.node.link
        assert link is not None
        target = self.mapper.target(state, self.seq + 1, time.monotonic(), self.width)
        rec = self.rec
        rec.set_time("frame", sequence=state.index)  # this thread's timeline position
        rec.set_time("time", duration=state.t)
        if target is None:
            self.lost_frames += 1  # nothing sent: the sim's deadman decelerates and holds
            rec.log(f"{paths.ROBOT}/target", rr.Clear(recursive=False))
        else:
            link.send(target)
            self.seq = target.seq
            rec.log(f"{paths.ROBOT}/target", rr.Points3D(target.position[None], radii=0.01,
                                                         colors=(255, 200, 0)))
        robot, _ = link.latest()
        if robot is not None:
            rec.log(f"{paths.ROBOT}/ee", rr.Points3D(robot.ee_position[None], radii=0.01,
                                                     colors=(0, 200, 255)))

    def _health(self, perception: Perception, now: float) -> None:
        lat = self.times.summary()
        self.rec.set_time("time", duration=self.t_frame)
        for name, value in (("frames_dropped", perception.dropped),
                            ("rerun_frames_dropped", self.log_worker.dropped),
                            ("hands_p50_ms", lat.get("hands", {}).get("p50_ms", math.nan))):
            self.rec.log(f"{paths.HEALTH}/{name}", rr.Scalars(float(value)))
        self.node.health({
            "node": "daemon", "mode": self.opts.mode, "session": str(self.out),
            "uptime_s": now - self.t_start, "frames": self.frames,
            "frames_dropped": perception.dropped, "voice_events": self.n_voice,
            "targets_sent": self.seq, "hands_p50_ms": lat.get("hands", {}).get("p50_ms"),
            "frame_age_p50_ms": lat.get("frame_age", {}).get("p50_ms"),
            "segments": self._n_segments, "skills": self._skill_counts,
            **({"robot": self._teleop_summary()} if self.teleop else {}),
        })

    def _finish(self, ended_by: str, perception: Perception) -> dict[str, Any]:
        """Flush every file: the learner's last segments and skills, landmarks, summary."""
        assert self.out is not None
        self.log_worker.close()
        if self.learner is not None:
            learned = self.learner.finish()
            self._publish_learned()  # what the end of the stream completed
        else:
            assert self._voice_file is not None
            self._voice_file.close()
            learned = {"voice_events": self.n_voice, "segments": {}, "skills": {},
                       "notices": {}}
        self.traj.close()
        self.landmarks.save(self.out / "landmarks.npz")
        n = max(self.frames, 1)
        summary: dict[str, Any] = {
            "session": str(self.out), "source": self.opts.source, "mode": self.opts.mode,
            "ended_by": ended_by,
            "frames": self.frames, "frames_read": perception.frames_read,
            "detection_rate": self.detected / n, "valid_rate": self.valid / n,
            "depth_sources": self.landmarks.source_counts(),
            "tracked_point": self.cfg.tracking.point,
            **learned,
            "latency": self.times.summary(),
            "drops": perception.dropped,
            "rerun_frames_dropped": self.log_worker.dropped,
            "wall_s": time.monotonic() - self.t_start,
        }
        if self.teleop:
            summary["teleop"] = self._teleop_summary()
        atomic_write_json(self.out / "summary.json", summary)
        self.rec.flush()
        return summary

    def _teleop_summary(self) -> dict[str, Any]:
        link = self.node.link
        assert link is not None
        robot, _ = link.latest()
        return {"targets_sent": self.seq, "frames_without_track": self.lost_frames,
                "robot_states": link.states,
                "robot_last_seq": None if robot is None else robot.last_seq,
                "robot_rejected": None if robot is None else robot.rejected}
