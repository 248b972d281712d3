"""The asyncio shell of `lfd-daemon run`: one `Session` driven live, with Zenoh and Rerun.

- Startup is an `AsyncExitStack`: each resource is pushed as it is created, together with the
  shutdown step that ends it, so a failure (or a signal) anywhere unwinds exactly what exists,
  and the normal end unwinds it in order: stop capture, record the frames still queued,
  close the Rerun worker, finish the session (last segments, skills.json, landmarks,
  summary), send a hold, close Zenoh, close the robot view (teleop: its last batch; it
  re-raises its thread's error), flush Rerun.
  Each step runs in a thread of its own under `asyncio.timeout` and is logged when it times
  out; the next one runs anyway.
- Running is a `TaskGroup`: frames, health, and a watch that raises the first stage failure.
  Blocking C stages stay off the loop: camera reader and MediaPipe (`workers.Perception`),
  keyword spotting (its own thread), Rerun frame logging with its JPEG encoding
  (`LatestWorker`); they hand results in with `call_soon_threadsafe` (frames into a
  latest-wins `LoopSlot`). The session tracks each frame and sends its target on the loop;
  recording it (Rerun, run files, learning) is one ordered worker's (`OrderedWorker`), so
  a release's learning never delays the next target.
- Teleop latency from the stamps the messages carry, into summary.json's `latency`:
  `capture_to_target` (a target's `t_sent` minus its frame's receipt), `target_to_arm` and
  `capture_to_arm` (the receipt of the state that echoes the target's sequence number minus
  each of those).
- One error path: a stage that fails cancels the group; the session is finished with what it
  has; `run` raises `StageError` naming the stage (exit 1). Signals: `lfd_daemon.signals`.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import copy
import dataclasses
import errno
import functools
import logging
import math
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from lfd_daemon import heap, sdnotify
from lfd_daemon.config import Config, expand
from lfd_daemon.contracts import EndedBy, Health, Summary, TeleopFigures
from lfd_daemon.daemon.ack import Acknowledger
from lfd_daemon.daemon.node import DaemonNode
from lfd_daemon.daemon.retention import apply_retention
from lfd_daemon.daemon.sinks import SinkSpec, open_sinks
from lfd_daemon.daemon.workers import (
    Detected,
    End,
    LatestWorker,
    LoopSlot,
    OrderedWorker,
    Perception,
    to_loop,
)
from lfd_daemon.errors import InputError, LfdError, StageError
from lfd_daemon.library.feed import LibraryFeed, open_library
from lfd_daemon.library.runs import absolute_spec
from lfd_daemon.logging_rerun.logger import RunLogger, finish_recording, flush_tick_s
from lfd_daemon.logging_rerun.robot import SESSION_JOINT_HZ, RobotLog, state_sample
from lfd_daemon.logging_rerun.rrdfile import GrowthWatch
from lfd_daemon.logging_rerun.status import RobotStatus
from lfd_daemon.messages import RobotState, Target, VoiceEvent
from lfd_daemon.perception.hands import load_hand_template
from lfd_daemon.perception.pose import open_detector, warm_up
from lfd_daemon.session import MODES, Session, Tracked
from lfd_daemon.signals import StopSignals
from lfd_daemon.skills import TaskModel
from lfd_daemon.sources import open_source
from lfd_daemon.sources.base import LIVE_KINDS
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink
from lfd_daemon.voice.stream import open_voice, parse_spec

log = logging.getLogger(__name__)
R = TypeVar("R")

HEALTH_PERIOD_S = 1.0
RRD_STALL_S = 10.0  # ten health periods, each logged to run.rrd
LINK_POLL_S = 0.1
DISK_POLL_S = 0.5  # at ~36 MB a minute, 0.3 MB between two looks
SIM_WAIT_S = 5.0
STATE_CLOCK_WINDOW_S = 1.0  # the sim's clock against the daemon's: least delay over this
EARLY_STATES = 100  # robot states kept before the first frame (2.5 s at the view's 40 Hz)
UNECHOED_TARGETS = 64  # targets whose echo in a state is waited for (2 s at 30 fps)
# a replayed recording's audio is fed this far ahead of its frames (`open_voice`): beyond
# the spotter's latency (p95 0.2-0.4 s), so each word is heard before the frames reach it
VOICE_AHEAD_S = 1.0
VOICE_DRAIN_S = 10.0  # at the end of a recording, wait this long for the spotter to finish
# frames tracked but not yet recorded before the loop takes no new one (the slot drops them):
# 1 s at 30 fps, several releases' worth of learning
RECORD_BACKLOG = 30
# frames waiting for Rerun logging before the oldest is dropped: the recording worker hands
# them on in bursts when it catches up after a release
RERUN_FRAMES_WAITING = 8
STEP_TIMEOUT_S = {"stop capture": 4.0, "close recording worker": 10.0,
                  "close rerun worker": 3.0, "finish session": 30.0,
                  "close skills view worker": 5.0,
                  "send hold": 1.0, "close zenoh": 3.0, "close robot view": 5.0,
                  "flush rerun": 10.0}


class SkillsViewAside:
    """The session's Rerun logger with the skills view drawn by a worker thread: at each
    release it integrates rollouts (15-35 ms beside the other threads), which on the loop
    delayed the next frame's target past its budget. The worker draws a copy of the task
    (0.3-1.4 ms to make), as it stood at the release."""

    def __init__(self, logger: RunLogger, worker: LatestWorker[tuple[float, TaskModel]]) -> None:
        self._worker = worker
        self.log_frame = logger.log_frame
        self.log_voice = logger.log_voice
        self.log_segment = logger.log_segment
        self.log_notice = logger.log_notice

    def log_skills(self, t: float, task: TaskModel) -> None:
        self._worker.put((t, copy.deepcopy(task)))


@dataclass(frozen=True)
class RunOptions:
    source: str
    voice: str | None = None
    mode: str = "both"
    sink: SinkSpec = SinkSpec()
    max_depth_m: float | None = None
    task: str | None = None  # teach this task library (--task)
    task_root: Path | None = None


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
        thread.join(0.1)  # it has handed over its result: no step outlives its future
        if not fut.done():
            fut.set_result(value) if ok else fut.set_exception(value)

    def work() -> None:
        try:
            result = fn()
        except BaseException as e:  # handed to the loop
            to_loop(loop, settle)(False, e)
        else:
            to_loop(loop, settle)(True, result)

    thread = threading.Thread(target=work, name=name, daemon=True)
    thread.start()
    return fut


class LeastDelay:
    """The smallest offset (receipt − stamp) over the last `window_s` of stamps: a burst's
    late deliveries do not count, and a clock that drifts is followed within the window.
    Amortised O(1) per sample (a monotonic queue)."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._q: collections.deque[tuple[float, float]] = collections.deque()

    def add(self, t: float, offset: float) -> None:
        q = self._q
        while q and q[-1][1] >= offset:
            q.pop()
        q.append((t, offset))
        while q[0][0] < t - self.window_s:
            q.popleft()

    @property
    def value(self) -> float:
        return self._q[0][1]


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
        # teleop's view of the arm (`_robot_state`): a state's own time (sim clock) onto the
        # run clock by two offsets: receipt (monotonic) minus sim time, the least delayed of
        # the last second (`LeastDelay`), and a frame's receipt minus its run time, the least
        # delayed yet. Receipt times alone come in bursts (Zenoh's batches) that left gaps
        # in the drawn motion; sim time alone drifts when the sim runs behind real time.
        self._state_lock = threading.Lock()
        self._sim_to_mono = LeastDelay(STATE_CLOCK_WINDOW_S)
        self._mono_minus_run = math.inf
        self._t_state_kept = -math.inf  # sim time of the last state handed to the view
        self._early: collections.deque[RobotState] = collections.deque(maxlen=EARLY_STATES)
        self._target_pos = np.full(3, np.nan)  # the last target sent; NaN while none
        # latency to the arm (`_arm_latency`): per target sent, not yet echoed by a state, its
        # frame's capture and its own stamp (monotonic); the echoes' (target → arm, capture →
        # arm) in seconds, from Zenoh's thread, until the loop adds them to the session's
        self._unechoed: collections.OrderedDict[int, tuple[float, float]] = (
            collections.OrderedDict())
        self._echoed: list[tuple[float, float]] = []
        self._t_target = -math.inf  # monotonic time it was sent
        self._robot_flags: tuple[bool, ...] | None = None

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
        vs = self.voice = stack.enter_context(open_voice(
            opts.voice, cfg, src.audio_path, src.transcript_path, src.audio_offset_s,
            paced_ahead_s=VOICE_AHEAD_S if src.paced else None))
        detector = stack.enter_context(open_detector(cfg.tracking))
        warm_up(detector, src.intrinsics.width, src.intrinsics.height)
        # --task: locked from here, closed after the session's finish (the stack unwinds)
        lib = None if opts.task is None else stack.enter_context(
            open_library(cfg, opts.task, opts.task_root))
        if await self._stopped():
            return False
        out = self.out = session_dir(expand(cfg.paths.runs_dir), datetime.now(UTC))
        try:
            out.mkdir(parents=True)
        except OSError as e:
            raise InputError(f"cannot create the session directory {out}: "
                             f"{e.strerror}") from None
        apply_retention(out, cfg.paths.keep_sessions, cfg.paths.max_runs_gb)
        rec = self.rec = open_sinks(out / "run.rrd", opts.sink, kind=opts.mode)
        self._push(stack, "flush rerun", lambda: finish_recording(rec, out / "run.rrd"))
        logger = self.logger = RunLogger(rec, cfg.rerun, kind=opts.mode)
        if self.teleop:  # the arm in the world, fed from Zenoh's thread (`_robot_state`)
            self.view = RobotLog(rec, joint_hz=SESSION_JOINT_HZ,
                                 frame_at=logger.frame_at).start()
            self._push(stack, "close robot view", self.view.close)
        node = self.node = DaemonNode(cfg.zenoh, self.keys, teleop=self.teleop,
                                      on_state=self._robot_state if self.teleop else None)
        self._push(stack, "close zenoh", node.close)
        if self.teleop:
            waiting = in_thread(lambda: node.wait_for_sim(SIM_WAIT_S), "wait for sim")
            woken = asyncio.ensure_future(self._wake.wait())
            await asyncio.wait([waiting, woken], return_when=asyncio.FIRST_COMPLETED)
            woken.cancel()
        feed = None if lib is None else LibraryFeed(
            lib, str(out.resolve()), cfg.calibration.T_base_camera,
            None if self.live_source else absolute_spec(opts.source))
        skills_view: LatestWorker[tuple[float, TaskModel]] = LatestWorker(
            lambda item: logger.log_skills(*item), "rerun-skills",
            to_loop(loop, lambda e: self._fail("rerun", e)))
        self._push(stack, "close skills view worker", skills_view.close)  # after the finish
        self.session = Session(cfg, out, SkillsViewAside(logger, skills_view),
                               source=opts.source, mode=opts.mode,
                               hand_template=template, truth_path=src.truth_path,
                               publisher=node,
                               log_frame=lambda *item: self.log_worker.put(item),
                               library=feed,
                               acknowledge=Acknowledger(cfg.voice.acknowledge),
                               stop=self._disarm)
        logger.log_static(self.session.T)
        if self.teleop:
            self._push(stack, "send hold", self._hold)
        self._push(stack, "finish session", self._finish)
        self.log_worker: LatestWorker[tuple] = LatestWorker(
            lambda item: logger.log_frame(*item), "rerun-frames",
            to_loop(loop, lambda e: self._fail("rerun", e)), depth=RERUN_FRAMES_WAITING)
        self._push(stack, "close rerun worker", self.log_worker.close)
        self.recorder = OrderedWorker("session-record",
                                      to_loop(loop, lambda e: self._fail("session", e)))
        self._push(stack, "close recording worker", self.recorder.close)
        self.slot: LoopSlot[Detected] = LoopSlot()
        self._voice_done = asyncio.Event()
        self._push(stack, "stop capture", lambda: self._stop_capture(vs.close))
        heap.settle()  # before the first frame: what startup made is never walked again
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
                if self.node.link is not None:
                    tasks.append(tg.create_task(self._robot_link(self.node.link)))
                tasks.append(tg.create_task(self._disk_watch()))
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
            if self.recorder.backlog >= RECORD_BACKLOG:
                await self._recorded(RECORD_BACKLOG)
        if not self.live_source:  # a recording's audio is spotted to its end, then all heard
            self.voice.hurry()
            try:
                async with asyncio.timeout(VOICE_DRAIN_S):
                    await self._voice_done.wait()
            except TimeoutError:
                log.warning("voice: still spotting %g s after the recording ended",
                            VOICE_DRAIN_S)
            await self._recorded(1)
            self.session.release_voice()  # the worker is idle: nothing else touches the session
        self.ended_by = EndedBy.END_OF_SOURCE
        self._wake.set()

    async def _recorded(self, below: int) -> None:
        """Until fewer than `below` frames wait for the recording worker."""
        await in_thread(lambda: self.recorder.wait_below(below), "wait for the recording")

    def _frame(self, d: Detected) -> None:
        """The frame's target goes out as soon as it is known; the frame is written, logged
        and learned from by the recording worker, in order, so the next frame's target never
        waits for it (a release learns and saves for 100-250 ms beside MediaPipe)."""
        self._run_clock(d)
        tracked = self.session.track_frame(d.frame, d.hands, d.detect_s)
        if self.teleop:
            t0 = time.monotonic()
            target = tracked.target
            robot = self._send(target)
        self.recorder.put(functools.partial(self._record, tracked, d.t_recv))
        if self.teleop:
            if target is not None:
                self.session.latency.add("capture_to_target", target.t_sent - d.t_recv)
            self._arm_latency(d.t_recv, target)
            self._robot_status(d.frame.t, target, robot, t0)
            self.session.latency.add("teleop", time.monotonic() - t0)

    def _record(self, tracked: Tracked, t_recv: float) -> None:
        """In the recording worker: the frame recorded; its age once it is (frame_age)."""
        self.session.record_frame(tracked)
        self.session.latency.add("frame_age", time.monotonic() - t_recv)

    def _send(self, target: Target | None) -> RobotState | None:
        """Publish the target (if any); the newest robot state."""
        link = self.node.link
        assert link is not None
        try:
            if target is not None:
                link.send(target)
            return link.latest()[0]
        except Exception as e:
            raise StageError("teleop", e) from e

    def _arm_latency(self, t_capture: float, target: Target | None) -> None:
        """Remember the target's stamps until a state echoes its sequence number; the echoes
        since the last call into the session's latencies (`target_to_arm`, `capture_to_arm`:
        the echoing state's receipt minus the target's stamp, minus its frame's capture)."""
        with self._state_lock:
            if target is not None:
                self._unechoed[target.seq] = (t_capture, target.t_sent)
                if len(self._unechoed) > UNECHOED_TARGETS:
                    self._unechoed.popitem(last=False)
            echoed, self._echoed = self._echoed, []
        for to_arm, capture_to_arm in echoed:
            self.session.latency.add("target_to_arm", to_arm)
            self.session.latency.add("capture_to_arm", capture_to_arm)

    def _robot_state(self, state: RobotState, t_recv: float) -> None:
        """A robot state, on Zenoh's thread, into the robot view (a queue append), one per
        pose period of the view (sim time): the view draws no more poses, and every state
        (250 Hz) cost the daemon frames (test_teleop, once: 20 drops of 97, 3 after). Until
        the first frame gives the run clock, the newest are kept for it."""
        with self._state_lock:
            self._sim_to_mono.add(state.t, t_recv - state.t)
            stamps = self._unechoed.get(state.last_seq)
            while self._unechoed and next(iter(self._unechoed)) <= state.last_seq:
                self._unechoed.popitem(last=False)  # echoed, or passed over by a newer one
            if stamps is not None:
                self._echoed.append((t_recv - stamps[1], t_recv - stamps[0]))
            if state.t < self._t_state_kept + self.view.pose_period_s - 1e-9:
                return
            self._t_state_kept = state.t
            if math.isfinite(self._mono_minus_run):
                self._draw(state)
            else:
                self._early.append(state)

    def _draw(self, state: RobotState) -> None:
        self.view.add(state_sample(state, self._t_run(state), self._target_pos))

    def _t_run(self, state: RobotState) -> float:
        return state.t + self._sim_to_mono.value - self._mono_minus_run

    def _run_clock(self, d: Detected) -> None:
        """The frame's offset to the run clock; on the first frame, the states kept since the
        run began are drawn."""
        off = d.t_recv - d.frame.t
        if not off < self._mono_minus_run:
            return
        with self._state_lock:
            first = not math.isfinite(self._mono_minus_run)
            self._mono_minus_run = off
            if first and self.teleop:
                for state in self._early:
                    if self._t_run(state) >= d.frame.t:
                        self._draw(state)
                self._early.clear()

    def _robot_status(self, t: float, target: Target | None, robot: RobotState | None,
                      now: float) -> None:
        """The status panel's robot line, when it changed: armed (the sim answers and is not
        disarmed), following (a target went out with this frame), holding (armed, no target:
        the sim holds), deadman (no target for longer than the sim's deadman), whether it
        follows another stream of targets than ours, disarmed, and armed again but waiting
        for our targets to pause (not following)."""
        if target is not None:
            self._target_pos, self._t_target = target.position, now
        else:
            self._target_pos = np.full(3, np.nan)
        armed = robot is not None and not robot.disarmed
        link = self.node.link
        waiting = link is not None and link.waiting_for_pause
        flags = (armed, armed and target is None, target is not None and not waiting,
                 now - self._t_target > self.cfg.robot.deadman_s,
                 link is not None and link.other_stream, robot is not None and robot.disarmed,
                 waiting)
        if flags != self._robot_flags:
            self._robot_flags = flags
            robot_status = self.logger.status.status.robot or RobotStatus()
            self.logger.status.set(t, robot=dataclasses.replace(
                robot_status, armed=flags[0], holding=flags[1], following=flags[2],
                deadman=flags[3], other_stream=flags[4], disarmed=flags[5],
                waiting_for_pause=flags[6]))

    async def _health(self) -> None:
        watchdog = sdnotify.Watchdog()  # systemd's WatchdogSec: pinged by the event loop only
        while True:
            watchdog.tick(time.monotonic())
            await asyncio.sleep(HEALTH_PERIOD_S)
            try:
                h = self.session.health(self._drops(), self._teleop_figures())
                self.node.health(h)
                self.logger.log_health(self.session.t_frame, h, self.log_worker.dropped)
                self._rates_status(h)
            except Exception as e:
                raise StageError("health", e) from e

    async def _robot_link(self, link: RobotLink) -> None:
        while True:  # a loss is logged within LINK_POLL_S of LINK_LOST_AFTER_S
            await asyncio.sleep(LINK_POLL_S)
            link.poll_link()

    async def _disk_watch(self) -> None:
        """Stop cleanly while the disk still holds the last segments, landmarks, summary; fail
        when run.rrd stopped growing (Rerun's writer gave up, saying so on stderr only)."""
        min_b = self.cfg.paths.min_free_mb * 1e6
        stall_s = max(RRD_STALL_S, 4 * flush_tick_s())  # a user's slower batcher too
        rrd, growth = self.out / "run.rrd", GrowthWatch(stall_s)
        while True:
            with contextlib.suppress(FileNotFoundError):
                if growth.stalled(time.monotonic(), os.path.getsize(rrd)):
                    raise StageError("rerun file", OSError(
                        errno.EIO, f"{os.strerror(errno.EIO)}: not grown for {stall_s:g} s "
                        "while the session logs to it every second (Rerun's own line above "
                        "says why)", str(rrd)))
            free_b = shutil.disk_usage(self.out).free
            if free_b < min_b:
                log.warning("%.1f MB free on the disk of %s, below paths.min_free_mb = %g: "
                            "stopping", free_b / 1e6, self.out, self.cfg.paths.min_free_mb)
                self.ended_by = EndedBy.LOW_DISK
                self._wake.set()
                return
            await asyncio.sleep(DISK_POLL_S)

    def _rates_status(self, h: Health) -> None:
        """The status panel's rates, once per health period: latency p95 (a frame's age when
        the session has handled it), drops, and the arm's gripper width and tracking error."""
        changes: dict[str, Any] = {
            "latency_p95_ms": self.session.latency.percentile_ms("frame_age", 95),
            "drops": h.frames_dropped + self.log_worker.dropped}
        link = self.node.link
        robot = None if link is None else link.latest()[0]
        if robot is not None:
            err = float(np.linalg.norm(self._target_pos - robot.ee_position))
            changes["robot"] = dataclasses.replace(
                self.logger.status.status.robot or RobotStatus(),
                gripper_width_m=robot.gripper_width,
                tracking_error_m=err if math.isfinite(err) else None)
        self.logger.status.set(self.session.t_frame, **changes)

    # -- shutdown steps (each in a thread of its own) --------------------------------------

    def _drops(self) -> int:
        return 0 if self.perception is None else self.perception.dropped + self.slot.dropped

    def _teleop_figures(self) -> TeleopFigures | None:
        link = self.node.link
        if link is None:
            return None
        robot, _ = link.latest()
        return self.session.teleop_figures(robot, link.states, link.link_figures())

    def _stop_capture(self, close_voice: Callable[[], None]) -> None:
        self._accepting = False
        if self.perception is not None:
            self.perception.stop(2.5)
        close_voice()
        self.vthread.join(1.0)
        if self.vthread.is_alive():
            log.warning("voice: the spotting thread did not stop")

    def _finish(self) -> None:
        if self.teleop:
            self._arm_latency(math.nan, None)  # the last echoes
        self.summary = self.session.finish(
            self.ended_by, drops=self._drops(),
            frames_read=0 if self.perception is None else self.perception.frames_read,
            rerun_frames_dropped=self.log_worker.dropped, teleop=self._teleop_figures())

    def _disarm(self, t: float) -> None:
        """A spoken "stop": the robot disarmed, from a thread of its own (the command waits
        for the sim's reply; the session's thread goes on). A failure is a warning: the
        session goes on either way."""
        link = self.node.link
        if link is None:
            return

        def call() -> None:
            try:
                link.command("disarm", {})
            except LfdError as e:
                log.warning("stop at t=%.2f s: the robot was not disarmed: %s", t, e)
                return
            log.warning("stop at t=%.2f s: robot %s disarmed; `lfd-daemon robot arm` to go on",
                        t, link.keys.robot)

        threading.Thread(target=call, name="disarm", daemon=True).start()

    def _hold(self) -> None:
        link = self.node.link
        if link is not None:
            link.send(self.session.mapper.hold(self.session.seq + 1, time.monotonic()))
