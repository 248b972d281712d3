"""Logs a run to Rerun under DESIGN.md's entity paths, on the `time` and `frame` timelines.

Images are JPEG-encoded and depth decimated in time (`rerun.depth_hz`) so a run file stays
small. One lock serialises every call: the daemon logs frames from a worker thread and events
from its loop, and `at` reads the frame index the frame logging appends to.
"""

from __future__ import annotations

import bisect
import collections
import contextlib
import os
import threading
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import rerun as rr

from lfd_daemon.config import RerunConfig
from lfd_daemon.contracts import Health
from lfd_daemon.logging_rerun import paths
from lfd_daemon.logging_rerun.blueprint import blueprint_for
from lfd_daemon.logging_rerun.rrdfile import check_whole
from lfd_daemon.logging_rerun.status import SessionStatus, StatusLog, skill_statuses
from lfd_daemon.messages import (
    Frame,
    HandObservation,
    HandState,
    Intrinsics,
    Notice,
    NoticeKind,
    Segment,
    VoiceEvent,
)
from lfd_daemon.perception.landmarks import (
    CONNECTIONS,
    INDEX_MCP,
    INDEX_TIP,
    MIDDLE_MCP,
    NAMES,
    WRIST,
    aperture_m,
)
from lfd_daemon.skills import TaskModel
from lfd_daemon.skills.rerun_log import log_skills

FRAME_INDEX_MAX = 20_000  # frames `at` can place an event on (11 min at 30 fps), then halved

_SEGMENT_COLORS = {
    "reach": (66, 135, 245), "grasp": (245, 66, 66), "move": (66, 245, 111),
    "position": (245, 200, 66), "release": (190, 66, 245),
}  # fmt: skip
# the skeleton without its 21 names (they hide a small hand; hover shows them), the tracked
# point (default index tip) larger; radii < 0 are UI points
_KEYPOINTS = np.arange(21)
_RADII_2D = np.where(_KEYPOINTS == INDEX_TIP, -5.0, -2.0)
_LOST_COLOR = (230, 40, 40)
_PALM = np.array([WRIST, INDEX_MCP, MIDDLE_MCP, 13, 17])  # wrist and the four knuckles
_TRIAD = rr.Arrows3D(vectors=0.05 * np.eye(3), colors=np.eye(3) * 255)  # x red, y green, z blue
_RAW_COLOR, _FILTERED_COLOR = (0, 160, 255), (255, 80, 0)
# what a discrete segment opens: grasp the carrying (split into move and position at release),
# release the next reach
_OPENS = {"grasp": "move/position", "release": "reach"}
_WORD_NOTICES = (NoticeKind.FAR_FROM_MOTION, NoticeKind.UNHEARD_CYCLE)
FLUSH_TICK_S = 0.25  # the SDK batcher's period (RERUN_FLUSH_TICK_SECS): the live viewer's lag
_FPS_FRAMES = 30  # the status panel's frame rate is over the last this many frames


def open_recording(save_path: Path | None, *, kind: str = "process", app_id: str = "lfd-daemon",
                   recording_id: str | None = None) -> rr.RecordingStream:
    """A recording saved to `save_path` with the layout of its kind of run (blueprint.py).

    The SDK's batcher is set (unless the environment says otherwise) to gather 0.25 s of rows
    per chunk instead of 0.05 s: each chunk carries its schema, and at 30 fps the default
    made the schemas most of a session's file (test_viewer_cost).
    """
    os.environ.setdefault("RERUN_FLUSH_TICK_SECS", str(FLUSH_TICK_S))
    rec = rr.RecordingStream(app_id, recording_id=recording_id or str(uuid.uuid4()))
    if save_path is not None:
        rec.save(str(save_path), default_blueprint=blueprint_for(kind))
    return rec


def flush_tick_s() -> float:
    """The SDK batcher's period in effect (the environment's, else ours)."""
    try:
        return float(os.environ["RERUN_FLUSH_TICK_SECS"])
    except (KeyError, ValueError):
        return FLUSH_TICK_S


def finish_recording(rec: Any, save_path: Path) -> None:
    """Flush `rec` (a RecordingStream, or a Tee with one), close its file (the stream's end
    message is written now, not when the stream is collected) and check the file is whole."""
    _close(rec)
    check_whole(save_path)


def _close(rec: Any) -> None:
    rec.flush()
    rec.disconnect()


@contextlib.contextmanager
def saved_recording(save_path: Path, *, kind: str) -> Iterator[rr.RecordingStream]:
    """`open_recording` for a block; the file is closed after it, and checked whole when the
    block succeeded (a failed block keeps its own error)."""
    rec = open_recording(save_path, kind=kind)
    try:
        yield rec
    finally:
        _close(rec)
    check_whole(save_path)


def _hand_skeleton() -> pa.Array:
    """The 21-point annotation context, built as Arrow directly: rerun 0.23.1 converts
    `ClassDescription` ids with `np.asarray(copy=...)`, which numpy 1.26 lacks (DECISIONS.md)."""
    desc = {"info": {"id": 0, "label": "hand", "color": None},
            "keypoint_annotations": [{"id": i, "label": n, "color": None}
                                     for i, n in enumerate(NAMES)],
            "keypoint_connections": [{"keypoint0": a, "keypoint1": b} for a, b in CONNECTIONS]}
    return pa.array([[{"class_id": 0, "class_description": desc}]],
                    type=rr.components.AnnotationContextBatch._ARROW_DATATYPE)


class RunLogger:
    """`status` holds the status panel: what this logger sees (frame rate, keywords, segments)
    it sets itself; the session sets the rest (`status.set(t, robot=..., skills=...)`)."""

    def __init__(self, rec: rr.RecordingStream, cfg: RerunConfig, kind: str = "process") -> None:
        self.rec = rec
        self.cfg = cfg
        learns = kind in ("process", "learn", "both")  # a session starts reaching
        self._fps_t: collections.deque[float] = collections.deque(maxlen=_FPS_FRAMES)
        self._t_depth = -np.inf
        self._t_image = -np.inf
        self._pinhole: Intrinsics | None = None
        self._lock = threading.RLock()
        self._frame_t: list[float] = []  # times and indices of recent frames, for `at`
        self._frame_i: list[int] = []
        self.status = StatusLog(rec, SessionStatus(kind, segment_open="reach" if learns
                                                   else None), frame_at=self.frame_at)
        self._triad_shown = False
        self._log_styles()

    def _log_styles(self) -> None:
        """What every frame's points share, static: a frame then logs only their positions
        (a Points3D with its styles costs 3× one with positions only). A clear empties the
        positions and leaves the styles."""
        rec = self.rec
        rec.log(paths.LANDMARKS2D, rr.Points2D.from_fields(
            class_ids=[0], keypoint_ids=_KEYPOINTS, radii=_RADII_2D, show_labels=False),
            static=True)
        rec.log(paths.LANDMARKS3D, rr.Points3D.from_fields(
            class_ids=[0], keypoint_ids=_KEYPOINTS, show_labels=False), static=True)
        rec.log(paths.TIP_RAW, rr.Points3D.from_fields(radii=[0.005], colors=[_RAW_COLOR]),
                static=True)
        rec.log(paths.TIP_FILTERED, rr.Points3D.from_fields(radii=[0.008],
                                                            colors=[_FILTERED_COLOR]),
                static=True)

    def log_static(self, T_base_cam: np.ndarray) -> None:
        with self._lock:
            self._log_static(T_base_cam)

    def _log_static(self, T_base_cam: np.ndarray) -> None:
        rec = self.rec
        rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(paths.CAMERA, rr.Transform3D(translation=T_base_cam[:3, 3],
                                             mat3x3=T_base_cam[:3, :3]), static=True)
        rec.log(paths.CAMERA, rr.AnnotationContext.from_fields(context=_hand_skeleton()),
                static=True)
        rec.log(paths.HAND_LOST, rr.SeriesPoints(colors=[_LOST_COLOR], names=["hand lost"],
                                                 markers=["cross"], marker_sizes=[5.0]),
                static=True)

    def _time(self, index: int, t: float) -> None:
        self.rec.set_time("frame", sequence=index)
        self.rec.set_time("time", duration=t)
        if not self._frame_t or t > self._frame_t[-1]:
            if len(self._frame_t) >= FRAME_INDEX_MAX:
                del self._frame_t[: FRAME_INDEX_MAX // 2], self._frame_i[: FRAME_INDEX_MAX // 2]
            self._frame_t.append(t)
            self._frame_i.append(index)

    def at(self, t: float) -> None:
        """Both timelines at run time `t`: `frame` is the last frame logged at or before it, so
        a voice event or segment logged late (at release) still sits where it happened
        (before the frames kept: the oldest kept)."""
        with self._lock:
            self.rec.set_time("frame", sequence=self.frame_at(t))
            self.rec.set_time("time", duration=t)

    def frame_at(self, t: float) -> int:
        """The last frame logged at or before run time `t` (the oldest kept before them).
        Without the lock: the status panel asks from any thread while holding its own."""
        ts, ix = self._frame_t, self._frame_i
        k = min(bisect.bisect_right(ts, t + 1e-9) - 1, len(ix) - 1)  # `ix` may lag `ts` by one
        return ix[max(k, 0)] if ix else 0

    def log_frame(self, frame: Frame, obs: HandObservation, state: HandState,
                  raw_tip: np.ndarray, hand_quat_wxyz: np.ndarray | None = None) -> None:
        with self._lock:
            self._log_frame(frame, obs, state, raw_tip)
            self._log_hand_frame(obs, hand_quat_wxyz)

    def _log_hand_frame(self, obs: HandObservation, q: np.ndarray | None) -> None:
        """The filtered hand frame as a triad (x red, y green, z blue) on the palm's centre
        (wrist and knuckles); cleared while the orientation or the palm is not known. The
        quaternion goes as plain floats: `rr.Quaternion` fails on numpy 1.26 (`copy=`)."""
        palm = obs.xyz[_PALM]
        palm = palm[np.isfinite(palm).all(axis=1)] if obs.detected else palm[:0]
        if q is None or not np.isfinite(q).all() or not len(palm):
            if self._triad_shown:
                self.rec.log(paths.HAND_FRAME, rr.Clear(recursive=False))
                self._triad_shown = False
            return
        centre = palm.mean(axis=0)
        pose = rr.Transform3D(translation=centre,
                              quaternion=[float(q[1]), float(q[2]), float(q[3]), float(q[0])])
        if self._triad_shown:  # the arrows stand until the next clear
            self.rec.log(paths.HAND_FRAME, pose)
        else:
            self.rec.log(paths.HAND_FRAME, pose, _TRIAD)
            self._triad_shown = True

    def _log_frame(self, frame: Frame, obs: HandObservation, state: HandState,
                   raw_tip: np.ndarray) -> None:
        rec = self.rec
        self._time(frame.index, frame.t)
        ft = self._fps_t
        ft.append(frame.t)
        self.status.set(frame.t, fps=(len(ft) - 1) / (ft[-1] - ft[0]) if ft[-1] > ft[0] else None)
        k = frame.intrinsics
        if self._pinhole != k:
            rec.log(paths.IMAGE, rr.Pinhole(focal_length=[k.fx, k.fy],
                                            principal_point=[k.cx, k.cy],
                                            width=k.width, height=k.height,
                                            camera_xyz=rr.ViewCoordinates.RDF), static=True)
            self._pinhole = k
        if frame.t - self._t_image >= 1.0 / self.cfg.image_hz - 1e-6:
            self._t_image = frame.t
            bgr = frame.bgr()
            ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
            if ok:
                rec.log(paths.COLOR, rr.EncodedImage(contents=jpg.tobytes(),
                                                     media_type="image/jpeg"))
        if frame.depth is not None and frame.t - self._t_depth >= 1.0 / self.cfg.depth_hz - 1e-6:
            self._t_depth = frame.t
            # decimated in time only: a half-size image under the colour pinhole would be drawn
            # over a quarter of the camera view (and projected wrongly in 3-D)
            mm = np.rint(frame.depth * 1000.0).astype(np.uint16)
            rec.log(paths.DEPTH, rr.DepthImage(mm, meter=1000.0))
        if obs.detected:
            rec.log(paths.LANDMARKS2D, rr.Points2D.from_fields(positions=obs.px))
            rec.log(paths.LANDMARKS3D, rr.Points3D.from_fields(positions=obs.xyz))
        else:
            rec.log(paths.LANDMARKS2D, rr.Clear(recursive=False))
            rec.log(paths.LANDMARKS3D, rr.Clear(recursive=False))
            rec.log(paths.HAND_LOST, rr.Scalars(0.0))  # a red cross on the speed plot
        if np.all(np.isfinite(raw_tip)):
            rec.log(paths.TIP_RAW, rr.Points3D.from_fields(positions=raw_tip[None]))
        if state.valid:
            rec.log(paths.TIP_FILTERED, rr.Points3D.from_fields(positions=state.pos[None]))
            rec.log(paths.HAND_SPEED, rr.Scalars(float(np.linalg.norm(state.vel))))
            aperture = aperture_m(state.landmarks)
            if np.isfinite(aperture):
                rec.log(paths.HAND_APERTURE, rr.Scalars(aperture))
        else:
            rec.log(paths.TIP_FILTERED, rr.Clear(recursive=False))

    def log_voice(self, ev: VoiceEvent) -> None:
        with self._lock:
            self.at(ev.t)
            self.rec.log(paths.VOICE_WORDS, rr.TextLog(
                f"{ev.word} (voice: '{ev.spoken or ev.word}', {ev.engine}, conf {ev.conf:.2f})",
                level=rr.TextLogLevel.INFO))
            self.status.set(ev.t, last_keyword=ev.word, keyword_source=ev.engine,
                            keyword_t=ev.t)

    def log_notice(self, n: Notice) -> None:
        """What the motion says of the words, in the voice log beside them (a word far from
        any slow-down, a cycle with neither word heard), and the unheard cycles counted in
        the status panel; the other notices are the summary's and the terminal's."""
        if n.kind not in _WORD_NOTICES:
            return
        with self._lock:
            self.at(n.t)
            self.rec.log(paths.VOICE_WORDS, rr.TextLog(f"{n.kind}: {n.message}",
                                                       level=rr.TextLogLevel.WARN))
            if n.kind == NoticeKind.UNHEARD_CYCLE:
                self.status.set(n.t, unheard_cycles=self.status.status.unheard_cycles + 1)

    def log_skills(self, t: float, task: TaskModel) -> None:
        """The skills view (every demonstration with its rollout, static) and the status
        panel's skills with their demonstration counts, as the task stands at run time `t`."""
        with self._lock:
            log_skills(self.rec, task)
            self.status.set(t, skills=skill_statuses(task))

    def log_health(self, t: float, health: Health, rerun_frames_dropped: int) -> None:
        with self._lock:
            self.rec.set_time("time", duration=t)
            for name, value in (("frames_dropped", health.frames_dropped),
                                ("rerun_frames_dropped", rerun_frames_dropped),
                                ("hands_p50_ms", health.hands_p50_ms)):
                self.rec.log(f"{paths.HEALTH}/{name}",
                             rr.Scalars(np.nan if value is None else float(value)))

    def log_segment(self, seg: Segment) -> None:
        with self._lock:
            self._log_segment(seg)

    def _log_segment(self, seg: Segment) -> None:
        color = _SEGMENT_COLORS[seg.label]
        path = f"{paths.SEGMENTS}/{seg.label}"
        t_emit = seg.t_start if seg.discrete else seg.t_end
        self.status.set(t_emit, last_segment=seg.label,
                        segment_open=_OPENS.get(seg.label, self.status.status.segment_open))
        self.at(seg.t_start)
        # a marker at zero speed where the segment starts, for the speed plot
        self.rec.log(path, rr.Scalars(0.0),
                     rr.SeriesPoints(colors=[color], names=[seg.label], marker_sizes=[6.0]))
        if seg.discrete or seg.pos is None:
            self.rec.log(path, rr.TextLog(f"{seg.label} at {seg.t_start:.3f} s ({seg.source})"))
            if seg.source == "motion":  # beside the words heard: the one completed for them
                self.rec.log(paths.VOICE_WORDS, rr.TextLog(
                    f"{seg.label} (motion: not heard, placed at the hand's slow-down)",
                    level=rr.TextLogLevel.WARN))
                self.status.set(seg.t_start, last_keyword=seg.label, keyword_source="motion",
                                keyword_t=seg.t_start)
            return
        self.rec.log(f"{paths.HAND}/{path}", rr.LineStrips3D([seg.pos], colors=color))
        self.rec.log(path, rr.TextLog(
            f"{seg.label} {seg.t_start:.3f}–{seg.t_end:.3f} s (cycle {seg.cycle})"))
        # its span: a thick bar in its colour along the speed plot's zero line, one series
        # per cycle so that cycles are not joined
        span = f"{path}/span{seg.cycle}"
        self.rec.log(span, rr.SeriesLines(colors=[color], widths=[6.0], names=[seg.label]),
                     static=True)
        for t in (seg.t_start, seg.t_end):
            self.at(t)
            self.rec.log(span, rr.Scalars(0.0))
