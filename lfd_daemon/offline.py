"""`lfd-daemon process`: one recording through the session core, as fast as it goes.

The offline shell is a pipeline of threads joined by bounded queues (nothing is dropped and
memory stays flat): frames are decoded in a reader thread, MediaPipe runs in its own thread,
the `Session` runs here in a plain loop, and its frame logging (JPEG encoding, depth, points)
in a thread of its own, so on two cores a frame's decoding, detection and the rest overlap
and `process` takes little more than MediaPipe alone (`bench --only process`). The session
sees the frames in order, one at a time, so its files are those of a sequential loop. Every
keyword event of the recording is handed over up front (the session gates them by time).
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TypeVar

from lfd_daemon.config import Config
from lfd_daemon.contracts import EndedBy, Summary
from lfd_daemon.errors import InputError
from lfd_daemon.files import staged_dir
from lfd_daemon.library.feed import LibraryFeed, open_library
from lfd_daemon.library.runs import absolute_spec
from lfd_daemon.logging_rerun.logger import RunLogger, saved_recording
from lfd_daemon.messages import (
    Frame,
    HandObservation,
    HandState,
    Intrinsics,
    Notice,
    Segment,
    VoiceEvent,
)
from lfd_daemon.perception.hands import load_hand_template
from lfd_daemon.perception.observe import RawHand
from lfd_daemon.perception.pose import Detector, open_detector
from lfd_daemon.queues import put_unless_stopped
from lfd_daemon.session import Session
from lfd_daemon.session.runfiles import RUN_FILES
from lfd_daemon.skills import TaskModel
from lfd_daemon.sources import FrameSource, open_source

_END = object()
READER_NICE = 10
log = logging.getLogger(__name__)
T = TypeVar("T")
Detected = tuple[Frame, list[RawHand], float]  # a frame, its hands, MediaPipe's time (s)


def _threaded(items: Iterator[T], name: str, depth: int = 4, nice: int = 0) -> Iterator[T]:
    """`items` produced in a thread of their own, `depth` ahead; its error re-raised here (a
    corrupt file fails cleanly). Closing this iterator stops the thread and closes `items`
    in it, so a chain of these unwinds stage by stage. `nice`: added to the thread's own nice
    value (Linux schedules threads one by one), for a stage that has slack."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def produce() -> None:
        if nice:
            os.nice(nice)  # this thread only, on Linux
        try:
            for item in items:
                if not put_unless_stopped(q, item, stop):
                    return
            q.put(_END)
        except BaseException as e:  # handed to the consumer
            q.put(e)
        finally:
            _close(items)

    th = threading.Thread(target=produce, name=name, daemon=True)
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


def _detect(frames: Iterator[Frame], detector: Detector) -> Iterator[Detected]:
    """Closed, it closes `frames` too: the reader stops before the source is released (a
    `for` loop leaves its iterator open, and `process` holds it, so nothing else would)."""
    try:
        for frame in frames:
            t0 = time.perf_counter()
            hands = detector.detect(frame.rgb())
            yield frame, hands, time.perf_counter() - t0
    finally:
        _close(frames)


def _close(items: Iterator) -> None:
    """Close a stage's input if it can be (a generator: its `finally` runs now)."""
    close = getattr(items, "close", None)
    if close is not None:
        close()


class _FrameLogThread:
    """The run's Rerun logger with `log_frame` on a thread of its own, in order and never
    dropped. Every other call first waits for the frames queued before it, so run.rrd gets
    what inline logging wrote, in the same order (and a skill model is logged as it is then).
    The thread's error is raised at the next call."""

    def __init__(self, logger: RunLogger, depth: int = 8) -> None:
        self._logger = logger
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="rerun-frames", daemon=True)
        self._thread.start()

    def log_frame(self, frame: Frame, obs: HandObservation, state: HandState,
                  raw_tip: object, hand_quat_wxyz: object = None) -> None:
        self._check()
        self._q.put((frame, obs, state, raw_tip, hand_quat_wxyz))

    def log_voice(self, ev: VoiceEvent) -> None:
        self.drain()
        self._logger.log_voice(ev)

    def log_segment(self, seg: Segment) -> None:
        self.drain()
        self._logger.log_segment(seg)

    def log_notice(self, n: Notice) -> None:
        self.drain()
        self._logger.log_notice(n)

    def log_skills(self, t: float, task: TaskModel) -> None:
        self.drain()
        self._logger.log_skills(t, task)

    def drain(self) -> None:
        """Wait until every queued frame is logged."""
        self._q.join()
        self._check()

    def close(self) -> None:
        """Log what is queued, then stop the thread (its error is raised by `drain`)."""
        self._q.put(_END)
        self._thread.join()

    def _check(self) -> None:
        if self._error is not None:
            raise self._error

    def _work(self) -> None:
        while True:
            item = self._q.get()
            try:
                if item is _END:
                    return
                if self._error is None:  # after an error, the rest is only taken off
                    self._logger.log_frame(*item)
            except BaseException as e:  # raised in the session's thread
                self._error = e
            finally:
                self._q.task_done()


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


def process(
    cfg: Config, source: str, out: Path, *, intrinsics: Intrinsics | None = None,
    fps: float | None = None, max_depth_m: float | None = None, voice: str | None = None,
    task: str | None = None, task_root: Path | None = None,
) -> Summary:
    """Run one recording; write the run files into `out`; return the summary. `task`: also
    teach that task library (under `task_root`, default <paths.data_dir>/tasks).

    The files are written into a sibling directory that replaces `out`'s run files only when
    the whole recording went through: an error halfway leaves no partial run (DECISIONS.md).
    """
    template = load_hand_template(cfg.tracking)
    with contextlib.ExitStack() as stack:
        src = stack.enter_context(open_source(source, cfg.camera, intrinsics=intrinsics,
                                              fps=fps, max_depth_m=max_depth_m))
        events = _voice_events(voice, cfg, src)  # checked before MediaPipe loads
        detector = stack.enter_context(open_detector(cfg.tracking))
        feed = None
        if task is not None:  # locked for the run; a new one unsaved at a failure is removed
            lib = stack.enter_context(open_library(cfg, task, task_root))
            feed = LibraryFeed(lib, str(out.resolve()), cfg.calibration.T_base_camera,
                               absolute_spec(source))
        work = stack.enter_context(staged_dir(out, RUN_FILES + ("run.rrd", "demos")))
        # closed and checked before the staged files move (the stack unwinds in reverse)
        rec = stack.enter_context(saved_recording(work / "run.rrd", kind="process"))
        run_logger = RunLogger(rec, cfg.rerun, kind="process")
        logger = _FrameLogThread(run_logger)
        stack.callback(logger.close)  # before the recording closes
        session = Session(cfg, work, logger, source=source, mode="learn",
                          hand_template=template, truth_path=src.truth_path, name=out,
                          library=feed)
        run_logger.log_static(session.T)
        for ev in events:
            session.on_voice(ev)
        progress = _Progress(src.n_frames)
        # decoding (7 ms a frame, no GIL) runs `depth` frames ahead, so it can wait: niced, it
        # gives way to MediaPipe's threads on a shared core (DECISIONS.md)
        frames = _threaded(iter(src), "frame-reader", nice=READER_NICE)
        detected = _threaded(_detect(frames, detector), "hands")
        try:
            t_prev = time.perf_counter()
            for frame, hands, hands_s in detected:
                session.latency.add("read", time.perf_counter() - t_prev)  # waiting for it
                session.on_frame(frame, hands, hands_s)
                progress.update(session.frames)
                t_prev = time.perf_counter()
        except BaseException:
            detected.close()  # the threads stop before the session's files close
            session.close()
            raise
        finally:
            progress.done()
        if session.frames == 0:
            session.close()
            raise InputError(f"{source}: no frames")
        session.release_voice()
        logger.drain()  # a frame logging error fails the run before its summary is written
        return session.finish(EndedBy.END_OF_SOURCE, frames_read=session.frames)
