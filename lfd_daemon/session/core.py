"""One run of the pipeline, the same for `process` and `run`: the synchronous core both drive.

Per frame (`on_frame`): MediaPipe's hands (found by the shell, the expensive threaded part)
→ depth, Kalman, tracked point, hand orientation → the gripper after the keyword events
whose word has ended by this frame's time (as it would have been heard live) → a teleop
target (`track_frame`: the daemon sends it here) → Rerun and the run files → those events
heard → segmenter and skills (`record_frame`). Keyword events (`on_voice`) wait in the session
until the frames catch up, so a file spotted faster than real time and a transcript read at
once give the same run.
`finish` flushes everything and returns the `Summary`.

No threads, devices or sockets here: the shell hands in the logger and the publisher.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.contracts import (
    EndedBy,
    EventKind,
    Health,
    LinkFigures,
    SkillEvent,
    Summary,
    TeleopFigures,
    TipDepth,
    to_json,
)
from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.filtering.rotation import HandOrientation, RotationOutput
from lfd_daemon.library.feed import UNDO, LibraryFeed
from lfd_daemon.messages import Frame, HandObservation, HandState, RobotState, Target, VoiceEvent
from lfd_daemon.perception.observe import RawHand
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.session.accuracy import accuracy_against_truth
from lfd_daemon.session.latency import Latencies
from lfd_daemon.session.learn import TaskLearner
from lfd_daemon.session.ports import Logger, Publisher
from lfd_daemon.session.runfiles import (
    LANDMARK_SPOOL,
    SpooledLandmarks,
    TrajectoryWriter,
    VoiceLog,
    voice_record,
)
from lfd_daemon.session.track import HandTrack
from lfd_daemon.skills.store import task_to_dict
from lfd_daemon.teleop import GripperWidth, OrientationClutch, TeleopMapper

log = logging.getLogger(__name__)

MODES = ("teleop", "learn", "both")
FrameLog = Callable[[Frame, HandObservation, HandState, np.ndarray, np.ndarray], None]
# an accepted grasp/release, at once: word, its time (s, run clock), source (voice | motion)
Acknowledge = Callable[[str, float, str], None]
STOP = "stop"  # the keyword event (voice.keywords, opt-in) that disarms a teleop session's robot


@dataclass(frozen=True)
class Tracked:
    """A frame between `track_frame` and `record_frame`: its state and target (None: no
    track, nothing to send: the robot's deadman holds), and what recording it needs."""

    frame: Frame
    obs: HandObservation
    state: HandState
    target: Target | None
    rot: RotationOutput
    measured_quat_wxyz: np.ndarray  # the frame's unfiltered hand frame
    due: list[VoiceEvent]


class Session:
    """Owns one run directory `out` (which exists) from the first frame to `finish`.

    `log_frame` is where a frame's Rerun logging goes (default `logger.log_frame`, inline;
    the daemon hands it to a worker thread that drops what it has no time for).
    `name` is the run's directory as reported when `out` is where it is staged (`process`).
    `library`: the task library this run teaches (--task): each finished cycle goes into it,
    a heard "undo" takes the last one out (the shell opens and closes it).
    `acknowledge` is told of every accepted event (the daemon's terminal line and earcon).
    """

    def __init__(
        self, cfg: Config, out: Path, logger: Logger, *, source: str, mode: str = "learn",
        hand_template: np.ndarray | None = None, truth_path: Path | None = None,
        publisher: Publisher | None = None, log_frame: FrameLog | None = None,
        name: Path | None = None,
        library: LibraryFeed | None = None,
        acknowledge: Acknowledge | None = None,
        stop: Callable[[float], None] | None = None,
    ) -> None:
        """`stop(t)`: a heard "stop" (at `t`, run clock) in a teleop session; it never reaches
        the segmenter."""
        if mode not in MODES:
            raise InputError(f"--mode {mode!r}: expected one of {', '.join(MODES)}")
        self.cfg, self.out, self.logger = cfg, out, logger
        self.name = out if name is None else name
        self.source, self.mode = source, mode
        self.teleop = mode in ("teleop", "both")
        self.learn = mode in ("learn", "both")
        self._truth_path = truth_path
        self._publisher = publisher
        self._log_frame = logger.log_frame if log_frame is None else log_frame
        self._acknowledge = acknowledge
        self._stop = stop if self.teleop else None
        self._n_acked = 0  # learner segments looked at for motion-completed events
        self.T = np.asarray(cfg.calibration.T_base_camera, dtype=np.float64)
        self.latency = Latencies()
        self.track = HandTrack(cfg, hand_template)
        self.orientation = HandOrientation(cfg.orientation)
        self.mapper = TeleopMapper(self.T, np.asarray(cfg.robot.gripper_down_quat_wxyz, float))
        self.clutch = OrientationClutch(cfg.teleop, self.T, self.mapper.quat_wxyz)
        self.gripper = GripperWidth(cfg.teleop, cfg.robot.gripper_max_width_m)
        self.seq = 0  # targets sent
        self.lost_frames = 0  # teleop: frames without a track, so without a target
        self.frames = self.detected = self.valid = 0
        self.n_voice = 0
        self.t_frame = 0.0  # run time of the newest frame
        self._tip_depths: list[float] = []  # min/max/median need them all; 8 B a frame
        self._pending: list[VoiceEvent] = []
        self._n_segments = 0
        self._skill_counts: dict[str, int] = {}
        self._closed = False
        self.t_start = time.monotonic()
        self._traj = TrajectoryWriter(out / "trajectory.csv")
        self._voice = VoiceLog(out / "voice.jsonl")
        self._landmarks = SpooledLandmarks(out / LANDMARK_SPOOL)
        self.learner = TaskLearner(cfg, out, logger, self.T) if self.learn else None
        self._library = library
        self._n_taught = 0  # the learner's segments handed to the library

    # -- per frame and per event ----------------------------------------------------------

    def on_frame(self, frame: Frame, hands: list[RawHand],
                 hands_s: float) -> tuple[HandState, Target | None]:
        """One detected frame, whole: `track_frame`, then `record_frame`."""
        tracked = self.track_frame(frame, hands, hands_s)
        self.record_frame(tracked)
        return tracked.state, tracked.target

    def track_frame(self, frame: Frame, hands: list[RawHand], hands_s: float) -> Tracked:
        """The frame's hand state and, when teleoperating, the target to send, before
        anything is written, logged or learned, so the shell can send it at once. The
        keyword events whose word has ended by the frame set the gripper first.

        `record_frame` completes each frame, in order; the daemon runs it in a thread of
        its own (a release learns for tens of milliseconds), so tracking touches nothing
        recording does, and records what it hands over in `Tracked`."""
        t0 = time.monotonic()
        obs, state = self.track.step(frame.index, frame.t, hands, frame.depth,
                                     frame.intrinsics)
        rot = self.orientation.step(frame.t, obs.xyz if obs.detected else None, obs.handedness)
        due = self._due(frame.t)
        for ev in due:
            self.gripper.on_word(ev.word)
        target = None
        if self.teleop:
            target = self.mapper.target(state, self.seq + 1, time.monotonic(),
                                        self.gripper.on_state(state),
                                        self.clutch.step(rot))
            if target is None:
                self.lost_frames += 1
            else:
                self.seq = target.seq
        self.latency.add("hands", hands_s)
        self.latency.add("track", time.monotonic() - t0)
        return Tracked(frame, obs, state, target, rot, self.orientation.measured, due)

    def record_frame(self, tr: Tracked) -> None:
        """The tracked frame into Rerun and the run files, its keyword events heard, then
        segmentation and learning."""
        frame, obs, state = tr.frame, tr.obs, tr.state
        t1 = time.monotonic()
        self._log_frame(frame, obs, state, self.track.point(obs.xyz), tr.rot.quat_wxyz)
        self._traj.write(state, tr.rot)
        self._landmarks.add(obs, tr.measured_quat_wxyz)
        t2 = time.monotonic()
        for ev in tr.due:
            self._heard(ev)
        if self.learner is not None:
            self.learner.on_state(state, tr.rot)
            self._ack_motion()
            self._publish_learned()
            if self._library is not None:
                self._library.on_state(state)
                self._teach()
        t3 = time.monotonic()
        self.latency.add("log", t2 - t1)
        if self.learn:
            self.latency.add("learn", t3 - t2)
        self.frames += 1
        self.t_frame = frame.t
        self.detected += obs.detected
        self.valid += state.valid
        if state.valid:
            self._tip_depths.append(float(state.pos[2]))

    def on_voice(self, ev: VoiceEvent) -> None:
        """A keyword event, in any order; it takes effect once a frame reaches its end."""
        self._pending.append(ev)

    def release_voice(self) -> None:
        """Every waiting event now: the recording has ended and its audio was all spotted."""
        for ev in self._due(math.inf):
            self.gripper.on_word(ev.word)
            self._heard(ev)

    def _due(self, t: float) -> list[VoiceEvent]:
        """The waiting events whose word has ended by `t`, taken out in order of their end."""
        self._pending.sort(key=lambda e: e.t_end)
        n = next((k for k, e in enumerate(self._pending) if e.t_end > t), len(self._pending))
        due, self._pending = self._pending[:n], self._pending[n:]
        return due

    def _heard(self, ev: VoiceEvent) -> None:
        self.n_voice += 1
        if self._publisher is not None:
            self._publisher.event(EventKind.VOICE, voice_record(ev))  # before its segments
        self._voice.write(ev)
        self.logger.log_voice(ev)
        if ev.word == UNDO and self._library is not None and self.learner is not None:
            self._teach()  # every cycle released before the word is in the library
            self.learner.notice(self._library.undo(ev.t_start))
            return
        if self._acknowledge is not None:
            self._acknowledge(ev.word, ev.t, "voice")
        if ev.word == STOP and self._stop is not None:
            self._stop(ev.t)
            return
        if self.learner is not None:
            self.learner.on_voice(ev)
            self._ack_motion()
            self._publish_learned()

    def _teach(self) -> None:
        """The learner's new segments into the task library (it adds a cycle at release)."""
        if self._library is None or self.learner is None:
            return
        for seg in self.learner.segments[self._n_taught:]:
            for n in self._library.on_segment(seg):
                self.learner.notice(n)
        self._n_taught = len(self.learner.segments)

    def _ack_motion(self) -> None:
        """The grasps and releases motion fusion completed since the last look."""
        learner = self.learner
        if learner is None or self._acknowledge is None:
            return
        for seg in learner.segments[self._n_acked:]:
            if seg.source == "motion":
                self._acknowledge(seg.label, seg.t_start, "motion")
        self._n_acked = len(learner.segments)

    def _publish_learned(self) -> None:
        """New segments and changed skills → events; the skills queryable's new snapshot."""
        learner = self.learner
        if learner is None or self._publisher is None:
            return
        for seg in learner.segments[self._n_segments:]:
            self._publisher.event(EventKind.SEGMENT, segment_record(seg))
        self._n_segments = len(learner.segments)
        counts = {n: s.count for n, s in learner.task.skills.items() if s.count}
        if counts == self._skill_counts:
            return
        skills = task_to_dict(learner.task)["skills"]
        self._publisher.set_skills({n: d for n, d in skills.items() if d["count"]})
        for name, count in counts.items():
            if self._skill_counts.get(name) != count:
                self._publisher.event(EventKind.SKILL, to_json(SkillEvent(name, count)))
        self._skill_counts = counts

    # -- figures --------------------------------------------------------------------------

    def teleop_figures(self, robot: RobotState | None, robot_states: int,
                       link: LinkFigures) -> TeleopFigures:
        return TeleopFigures(self.seq, self.lost_frames, robot_states,
                             None if robot is None else robot.last_seq,
                             None if robot is None else robot.rejected, link,
                             self.clutch.clamped)

    def health(self, frames_dropped: int, teleop: TeleopFigures | None) -> Health:
        return Health(
            node="daemon", mode=self.mode, session=str(self.name),
            uptime_s=time.monotonic() - self.t_start, frames=self.frames,
            frames_dropped=frames_dropped, voice_events=self.n_voice, targets_sent=self.seq,
            hands_p50_ms=self.latency.p50_ms("hands"),
            frame_age_p50_ms=self.latency.p50_ms("frame_age"),
            segments=0 if self.learner is None else len(self.learner.segments),
            skills=dict(self._skill_counts), robot=teleop)

    # -- the end --------------------------------------------------------------------------

    def finish(self, ended_by: EndedBy, *, frames_read: int, drops: int = 0,
               rerun_frames_dropped: int = 0, teleop: TeleopFigures | None = None) -> Summary:
        """Flush every file (each one also when another fails): the learner's last
        segments and skills, trajectory, voice, landmarks; then summary.json."""
        with contextlib.ExitStack() as closing:
            closing.callback(self.close)
            if self.learner is not None:
                self.learner.finish()
                self._ack_motion()
                self._publish_learned()  # what the end of the stream completed
                self._teach()
        learner = self.learner
        n = max(self.frames, 1)
        d = self._tip_depths
        summary = Summary(
            session=str(self.name), source=self.source, mode=self.mode, ended_by=ended_by,
            frames=self.frames, frames_read=frames_read, detection_rate=self.detected / n,
            valid_rate=self.valid / n, depth_sources=self._landmarks.source_counts(),
            tracked_point=self.cfg.tracking.point,
            tip_depth_m=TipDepth(min(d), max(d), float(np.median(d))) if d else None,
            voice_events=self.n_voice,
            segments={} if learner is None else learner.segment_counts(),
            skills={} if learner is None else learner.skill_figures(),
            notices={} if learner is None else learner.notice_counts(),
            latency=self.latency.summary(), drops=drops,
            rerun_frames_dropped=rerun_frames_dropped, wall_s=time.monotonic() - self.t_start,
            teleop=teleop,
            accuracy=accuracy_against_truth(self._truth_path, self.out / "trajectory.csv",
                                            self.cfg.tracking.point))
        atomic_write_json(self.out / "summary.json", to_json(summary))
        return summary

    def close(self) -> None:
        """Close trajectory.csv and voice.jsonl and pack landmarks.npz, each even when another
        fails, without learning more (a run that ends in an input error); idempotent."""
        if self._closed:
            return
        self._closed = True
        with contextlib.ExitStack() as closing:
            closing.callback(self._landmarks.save, self.out / "landmarks.npz")
            closing.callback(self._voice.close)
            closing.callback(self._traj.close)
