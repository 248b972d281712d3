"""The asyncio shell of `lfd-daemon run`: one `Session` driven live, with Zenoh and Rerun.

- Startup is an `AsyncExitStack`: each resource is pushed as it is created, together with the
  shutdown step that ends it, so a failure (or a signal) anywhere unwinds exactly what exists,
  and the normal end unwinds it in order: stop capture, close the Rerun worker, finish the
  session (last segments, skills.json, landmarks, summary), send a hold, close Zenoh, flush
  Rerun. Each step runs in a thread of its own under `asyncio.timeout` and is logged when it
  times out; the next one runs anyway.
- Running is a `TaskGroup`: frames, health, and a watch that raises the first stage failure.
  Blocking C stages stay off the loop: camera reader and MediaPipe (`workers.Perception`),
  keyword spotting (its own thread), Rerun frame logging with its JPEG encoding
  (`LatestWorker`); they hand results in with `call_soon_threadsafe` (frames into a
  latest-wins `LoopSlot`). The session itself only ever runs on the loop.
- One error path: a stage that fails cancels the group; the session is finished with what it
  has; `run` raises `StageError` naming the stage (exit 1). Signals: `lfd_daemon.signals`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

from lfd_daemon import sdnotify
from lfd_daemon.config import Config, expand
from lfd_daemon.contracts import EndedBy, Summary, TeleopFigures
from lfd_daemon.daemon.ack import Acknowledger
from lfd_daemon.daemon.node import DaemonNode
from lfd_daemon.daemon.sinks import SinkSpec, open_sinks
from lfd_daemon.daemon.workers import Detected, End, LatestWorker, LoopSlot, Perception, to_loop
from lfd_daemon.errors import InputError, StageError
from lfd_daemon.logging_rerun.logger import RunLogger
from lfd_daemon.messages import VoiceEvent
from lfd_daemon.perception.hands import load_hand_template
from lfd_daemon.perception.pose import open_detector
from lfd_daemon.session import MODES, Session
from lfd_daemon.signals import StopSignals
from lfd_daemon.sources import open_source
from lfd_daemon.sources.base import LIVE_KINDS
from lfd_daemon.transport.keys import Keys
from lfd_daemon.voice.stream import open_voice, parse_spec

log = logging.getLogger(__name__)
R = TypeVar("R")

HEALTH_PERIOD_S = 1.0
SIM_WAIT_S = 5.0
VOICE_DRAIN_S = 10.0  # at the end of a recording, wait this long for the spotter to finish
STEP_TIMEOUT_S = {"stop capture": 4.0, "close rerun worker": 3.0, "finish session": 30.0,
                  "send hold": 1.0, "close zenoh": 3.0, "flush rerun": 10.0}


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


def check_clocks(source_kind: str, voice: str | None) -> None:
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


def in_thread(fn: Callable[[], R], name: str) -> asyncio.Future[R]:
    """`fn()` in a daemon thread of its own, as a future of the running loop. Not the
    default executor: `asyncio.run` waits for its threads, and a stuck step must not hold
    the exit."""
    loop = asyncio.get_running_loop()
    fut: asyncio.Future[R] = loop.create_future()

    def settle(ok: bool, value: Any) -> None:
        if not fut.done():
            fut.set_result(value) if ok else fut.set_exception(value)

    def work() -> None:
        try:
            result = fn()
        except BaseException as e:  # handed to the loop
            to_loop(loop, settle)(False, e)
        else:
            to_loop(loop, settle)(True, result)

    threading.Thread(target=work, name=name, daemon=True).start()
    return fut


def run_live(cfg: Config, opts: RunOptions, keys: Keys,
             on_started: Callable[[Path], None] | None = None) -> Summary | None:
    """One live session until the source ends or a signal; its summary (None: a signal came
    before the session directory existed). Raises `StageError` (after finishing the session)
    when a stage failed, `LfdError` when startup did."""
    return asyncio.run(LiveRun(cfg, opts, keys).main(on_started))


class LiveRun:
    def __init__(self, cfg: Config, opts: RunOptions, keys: Keys) -> None:
        if opts.mode not in MODES:
            raise InputError(f"--mode {opts.mode!r}: expected one of {', '.join(MODES)}")
        self.cfg, self.opts, self.keys = cfg, opts, keys
        self.teleop = opts.mode in ("teleop", "both")
        self.ended_by = EndedBy.SIGNAL
        self.failure: StageError | None = None
        self.summary: Summary | None = None
        self._accepting = True  # frames and words still reach the session
        self.perception: Perception | None = None  # once the capture threads run

    async def main(self, on_started: Callable[[Path], None] | None) -> Summary | None:
        loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()  # a signal, or the end of the source
        self._failed: asyncio.Future[StageError] = loop.create_future()
        with StopSignals(on_stop=self._wake.set, loop=loop) as signals:
            self._signals = signals
            async with contextlib.AsyncExitStack() as stack:
                if await self._start(stack, loop):
                    if on_started is not None:
                        on_started(self.out)
                    await self._run()
        if self.failure is not None:
            raise self.failure
        return self.summary  # None: a signal came before the session existed

    # -- startup --------------------------------------------------------------------------

    def _push(self, stack: contextlib.AsyncExitStack, name: str, fn: Callable[[], Any]) -> None:
        stack.push_async_callback(self._step, name, fn)

    async def _step(self, name: str, fn: Callable[[], Any]) -> None:
        timeout_s = STEP_TIMEOUT_S[name]
        t0 = time.monotonic()
        try:
            async with asyncio.timeout(timeout_s):
                await in_thread(fn, f"shutdown: {name}")
            log.debug("shutdown: %s took %.3f s", name, time.monotonic() - t0)
        except TimeoutError:
            log.warning("shutdown: %s did not finish within %g s; going on", name, timeout_s)
        except Exception as e:  # the next steps still run
            log.error("shutdown: %s failed: %s: %s", name, type(e).__name__, e)
            self._fail(name, e)

    async def _stopped(self) -> bool:
        await asyncio.sleep(0)  # let a pending signal handler run
        return self._signals.is_set()

    async def _start(self, stack: contextlib.AsyncExitStack,
                     loop: asyncio.AbstractEventLoop) -> bool:
        """Open everything in order; False when a signal came first (unwound by the stack)."""
        cfg, opts = self.cfg, self.opts
        template = load_hand_template(cfg.tracking)
        src = stack.enter_context(open_source(opts.source, cfg.camera, realtime=True,
                                              max_depth_m=opts.max_depth_m))
        check_clocks(src.kind, opts.voice)
        self.live_source = src.kind in LIVE_KINDS
        vs = stack.enter_context(open_voice(opts.voice, cfg, src.audio_path,
                                            src.transcript_path, src.audio_offset_s))
        detector = stack.enter_context(open_detector(cfg.tracking))
        if await self._stopped():
            return False
        out = self.out = session_dir(expand(cfg.paths.runs_dir), datetime.now(UTC))
        try:
            out.mkdir(parents=True)
        except OSError as e:
            raise InputError(f"cannot create the session directory {out}: "
                             f"{e.strerror}") from None
        rec = self.rec = open_sinks(out / "run.rrd", opts.sink)
        self._push(stack, "flush rerun", rec.flush)
        node = self.node = DaemonNode(cfg.zenoh, self.keys, teleop=self.teleop)
        self._push(stack, "close zenoh", node.close)
        if self.teleop:
            waiting = in_thread(lambda: node.wait_for_sim(SIM_WAIT_S), "wait for sim")
            woken = asyncio.ensure_future(self._wake.wait())
            await asyncio.wait([waiting, woken], return_when=asyncio.FIRST_COMPLETED)
            woken.cancel()
        logger = self.logger = RunLogger(rec, cfg.rerun)
        self.session = Session(cfg, out, logger, source=opts.source, mode=opts.mode,
                               hand_template=template, truth_path=src.truth_path,
                               publisher=node,
                               log_frame=lambda *item: self.log_worker.put(item),
                               acknowledge=Acknowledger(cfg.voice.acknowledge))
        logger.log_static(self.session.T)
        if self.teleop:
            self._push(stack, "send hold", self._hold)
        self._push(stack, "finish session", self._finish)
        self.log_worker: LatestWorker[tuple] = LatestWorker(
            lambda item: logger.log_frame(*item), "rerun-frames",
            to_loop(loop, lambda e: self._fail("rerun", e)))
        self._push(stack, "close rerun worker", self.log_worker.close)
        self.slot: LoopSlot[Detected] = LoopSlot()
        self._voice_done = asyncio.Event()
        self._push(stack, "stop capture", lambda: self._stop_capture(vs.close))
        self.vthread = vs.start_thread(to_loop(loop, self._voice),
                                       to_loop(loop, lambda e: self._fail("voice", e)),
                                       to_loop(loop, self._voice_done.set))
        self.perception = Perception(iter(src), detector, to_loop(loop, self._deliver),
                                     to_loop(loop, self.slot.end)).start()
        log.info("session %s: %s, voice %s, mode %s", out, opts.source, vs.description,
                 opts.mode)
        return not await self._stopped()

    # -- running --------------------------------------------------------------------------

    def _deliver(self, d: Detected) -> None:
        if self._accepting:
            self.slot.put(d)

    def _voice(self, ev: VoiceEvent) -> None:
        if self._accepting:
            self.session.on_voice(ev)

    def _fail(self, stage: str, e: BaseException) -> None:
        """The first failure wins; it cancels the running group (through `_watch`)."""
        if self.failure is None:
            self.failure = e if isinstance(e, StageError) else StageError(stage, e)
            self.ended_by = EndedBy.ERROR
            if not self._failed.done():
                self._failed.set_result(self.failure)

    async def _run(self) -> None:
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [tg.create_task(self._frames()), tg.create_task(self._health()),
                         tg.create_task(self._watch())]
                await self._wake.wait()
                for t in tasks:
                    t.cancel()
        except* StageError as eg:
            self._fail("", eg.exceptions[0])
        except* Exception as eg:  # a bug in the shell itself: the same one error path
            self._fail("daemon", eg.exceptions[0])

    async def _watch(self) -> None:
        raise await self._failed

    async def _frames(self) -> None:
        while True:
            item = await self.slot.get()
            if isinstance(item, End):
                if item.error is not None:
                    raise StageError(item.stage, item.error)
                break
            try:
                self._frame(item)
            except StageError:
                raise
            except Exception as e:
                raise StageError("session", e) from e
        if not self.live_source:  # a recording's audio is spotted to its end, then all heard
            try:
                async with asyncio.timeout(VOICE_DRAIN_S):
                    await self._voice_done.wait()
            except TimeoutError:
                log.warning("voice: still spotting %g s after the recording ended",
                            VOICE_DRAIN_S)
            self.session.release_voice()
        self.ended_by = EndedBy.END_OF_SOURCE
        self._wake.set()

    def _frame(self, d: Detected) -> None:
        state, target = self.session.on_frame(d.frame, d.hands, d.detect_s)
        if self.teleop:
            t0 = time.monotonic()
            link = self.node.link
            assert link is not None
            try:
                if target is not None:
                    link.send(target)
                robot, _ = link.latest()
            except Exception as e:
                raise StageError("teleop", e) from e
            self.logger.log_target(state, target, robot)
            self.session.latency.add("teleop", time.monotonic() - t0)
        self.session.latency.add("frame_age", time.monotonic() - d.t_recv)

    async def _health(self) -> None:
        watchdog = sdnotify.Watchdog()  # systemd's WatchdogSec: pinged by the event loop only
        while True:
            watchdog.tick(time.monotonic())
            await asyncio.sleep(HEALTH_PERIOD_S)
            try:
                h = self.session.health(self._drops(), self._teleop_figures())
                self.node.health(h)
                self.logger.log_health(self.session.t_frame, h, self.log_worker.dropped)
            except Exception as e:
                raise StageError("health", e) from e

    # -- shutdown steps (each in a thread of its own) --------------------------------------

    def _drops(self) -> int:
        return 0 if self.perception is None else self.perception.dropped + self.slot.dropped

    def _teleop_figures(self) -> TeleopFigures | None:
        link = self.node.link
        if link is None:
            return None
        robot, _ = link.latest()
        return self.session.teleop_figures(robot, link.states)

    def _stop_capture(self, close_voice: Callable[[], None]) -> None:
        self._accepting = False
        if self.perception is not None:
            self.perception.stop(2.5)
        close_voice()
        self.vthread.join(1.0)
        if self.vthread.is_alive():
            log.warning("voice: the spotting thread did not stop")

    def _finish(self) -> None:
        self.summary = self.session.finish(
            self.ended_by, drops=self._drops(),
            frames_read=0 if self.perception is None else self.perception.frames_read,
            rerun_frames_dropped=self.log_worker.dropped, teleop=self._teleop_figures())

    def _hold(self) -> None:
        link = self.node.link
        if link is not None:
            link.send(self.session.mapper.hold(self.session.seq + 1, time.monotonic()))
