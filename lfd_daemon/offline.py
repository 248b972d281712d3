"""`lfd-daemon process`: one recording through the session core, as fast as it goes.

The offline shell: frames are decoded in a reader thread (bounded queue, so nothing is
dropped and memory stays flat) while MediaPipe and the `Session` run here in a plain loop;
every keyword event of the recording is handed over up front (the session gates them by time).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from lfd_daemon.config import Config
from lfd_daemon.contracts import EndedBy, Summary
from lfd_daemon.errors import InputError
from lfd_daemon.files import staged_dir
from lfd_daemon.library.feed import LibraryFeed, open_library
from lfd_daemon.library.runs import absolute_spec
from lfd_daemon.logging_rerun.logger import RunLogger, open_recording
from lfd_daemon.messages import Frame, Intrinsics, VoiceEvent
from lfd_daemon.perception.hands import load_hand_template
from lfd_daemon.perception.pose import open_detector
from lfd_daemon.queues import put_unless_stopped
from lfd_daemon.session import Session
from lfd_daemon.session.runfiles import RUN_FILES
from lfd_daemon.sources import FrameSource, open_source

_END = object()
log = logging.getLogger(__name__)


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
        rec = open_recording(work / "run.rrd", kind="process")
        stack.callback(rec.flush)  # before the staged files move (callbacks run in reverse)
        logger = RunLogger(rec, cfg.rerun, kind="process")
        session = Session(cfg, work, logger, source=source, mode="learn",
                          hand_template=template, truth_path=src.truth_path, name=out,
                          library=feed)
        logger.log_static(session.T)
        for ev in events:
            session.on_voice(ev)
        progress = _Progress(src.n_frames)
        try:
            t_prev = time.perf_counter()
            for frame in _prefetch(iter(src)):
                t0 = time.perf_counter()
                session.latency.add("read", t0 - t_prev)
                hands = detector.detect(frame.rgb())
                session.on_frame(frame, hands, time.perf_counter() - t0)
                progress.update(session.frames)
                t_prev = time.perf_counter()
        except BaseException:
            session.close()
            raise
        finally:
            progress.done()
        if session.frames == 0:
            session.close()
            raise InputError(f"{source}: no frames")
        session.release_voice()
        return session.finish(EndedBy.END_OF_SOURCE, frames_read=session.frames)
