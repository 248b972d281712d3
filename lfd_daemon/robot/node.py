"""The sim's Zenoh node (shell): one loop thread owns the simulation, Zenoh only feeds it.

Zenoh's threads decode and validate targets (a malformed one is counted and dropped there,
never raised) and append them to an inbox; commands arrive on a queryable channel. The loop
thread drains both between batches of steps, so MuJoCo is only ever touched from one thread.
A flood is shed in the callback before anything else: beyond `TARGET_RATE_HZ` (a token
bucket, far above any sender's rate) a target is counted and dropped undecoded, and the
callback pauses: zenoh-python's callback thread sits behind a bounded channel, so the
transport pushes back on the sender (whose publisher then drops) instead of taking the GIL
from the loop hundreds of thousands of times a second. The loop judges at most `DRAIN_MAX`
targets per pass, so a pass stays short. An unthrottled flood from another process on
loopback (2-3 million puts in 4 s) kept the loop at a real-time factor of 0.97-1.0 in every
1 s window (on a machine that leaves the sim a core); the 1024-deep inbox without shedding
let it fall to 0.07-0.33.

Commands: `reset` (home pose, the object placed), `hold` (stop; the next target goes on),
`disarm` (stop and drop every target until `arm`: the operator's stop) and `arm` (which
never restarts a motion by itself: see `TargetGate.arm`). With a
`latch` file a disarm outlives the process, as a robot's user stop stays engaged until it is
released: the file is written (atomically) on disarm, removed on arm, and a node started
while it exists starts disarmed and says why.

Startup: queryables, subscriber, publishers, liveliness token, then the readiness line.
Shutdown (reverse): stop taking targets, hold, publish a last state, drop the token, close.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import zenoh

from lfd_daemon.errors import LfdError, ProtocolError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.messages import RobotState, Target
from lfd_daemon.transport.codec import decode_target, encode_state
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.pacing import Pacer, TokenBucket

if TYPE_CHECKING:  # rerun is imported only by a sim that records
    from lfd_daemon.logging_rerun.robot import RobotLog

log = logging.getLogger(__name__)
VERBS = ("reset", "hold", "arm", "disarm")
RELEASE = ("targets still coming from a sender that kept sending through the stop are dropped "
           "until they pause (its daemon stopped, or the teleop hand out of view and back)")

INBOX_MAX = 512  # targets waiting for the loop; beyond it the oldest are dropped and counted
DRAIN_MAX = 16  # targets judged per pass of the loop (≥ 4000 a second, 4× the bucket's)
TARGET_RATE_HZ = 1000.0  # targets a second the callback passes on (senders: 30-100 Hz) ...
TARGET_BURST = 500.0  # ... and at once; the rest are shed: counted, not decoded
SHED_PAUSE_S = 2e-3  # a shed target holds the callback thread this long (backpressure)
FAST_BATCH = 10  # steps between inbox drains when free-running
PACE_BATCH = 4  # paced: sleep until this many steps are due (a target wakes it at once)
PACE_MAX_BATCH = 20  # behind the clock: catch up this many at a time, inbox drained between
PACE_MAX_LAG_S = 0.25  # a scheduler hiccup this long is caught up (~25 ms of stepping); a
# longer stall is skipped and counted, so the sim never fast-forwards through seconds


class Simulation(Protocol):
    """What the node needs from `lfd_daemon.robot.sim.PandaSim`."""

    dt: float
    t: float

    def reset(self, object_pos: np.ndarray | None = None, object_yaw_rad: float = 0.0
              ) -> None: ...
    def submit(self, target: Target, t_recv: float) -> bool: ...
    def hold(self) -> None: ...
    def arm(self, armed: bool) -> None: ...
    def step(self, n: int) -> None: ...
    def state(self) -> RobotState: ...
    def object_position(self) -> np.ndarray: ...
    def object_pose(self) -> np.ndarray: ...


class SimNode:
    """Serve one simulation on `keys` over an open session."""

    def __init__(
        self, sim: Simulation, session: zenoh.Session, keys: Keys, *, state_hz: float,
        health_hz: float, fast: bool = False, view: RobotLog | None = None,
        latch: Path | None = None,
    ) -> None:
        """`view`: the Rerun robot log fed every step (`sim --rerun`; needs a `PandaSim`);
        `latch`: the file that keeps a disarm across restarts (none: it lives in the process)."""
        self.sim = sim
        self._latch = latch
        if latch is not None and latch.exists():
            sim.arm(False)
            log.warning("robot %s starts disarmed: an operator's stop is still engaged (%s); "
                        "`lfd-daemon robot arm` releases it", keys.robot, latch)
        self.view = view
        self.keys = keys
        self.fast = fast
        self._session = session
        self._state_every = max(1, round(1.0 / (state_hz * sim.dt)))
        self._health_period_s = 1.0 / health_hz
        self._lock = threading.Lock()
        self._inbox: deque[tuple[Target, float]] = deque()  # with time.monotonic() at receipt
        self._wake = threading.Event()
        self.codec_rejected = 0
        self.inbox_dropped = 0
        self.shed = 0
        self._bucket = TokenBucket(TARGET_RATE_HZ, TARGET_BURST)
        self.received = 0
        self.last_reject = ""
        self.states_sent = 0
        self.commands_answered = 0  # loop thread only
        self.commands_rejected = 0
        self._cmds = {
            verb: session.declare_queryable(keys.cmd(verb)) for verb in VERBS
        }
        self._sub = session.declare_subscriber(keys.target, self._on_target)
        self._state_pub = session.declare_publisher(
            keys.state, congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME, express=True,
        )
        self._health_pub = session.declare_publisher(keys.health("sim"))
        self._token = session.liveliness().declare_token(keys.health("sim"))

    def run(self, stop: Callable[[], bool],
            tick: Callable[[float], None] | None = None) -> None:
        """Step until `stop()`; paced to time.monotonic unless fast. `tick(now)` is called
        every pass (the systemd watchdog: a stalled loop stops vouching for itself)."""
        sim = self.sim
        pacer = Pacer(sim.dt, time.monotonic(), batch=PACE_BATCH, max_batch=PACE_MAX_BATCH,
                      max_lag_s=PACE_MAX_LAG_S)
        since_state = 0
        wall0 = health_wall = time.monotonic()
        health_steps = 0
        while not stop():
            if tick is not None:
                tick(time.monotonic())
            self._serve_commands()
            self._wake.clear()
            if self._drain():  # echo an accepted seq at once: latency is measured on it
                self._publish_state()
                since_state = 0
            if self.fast:
                n = FAST_BATCH
            else:
                now = time.monotonic()
                n = pacer.due(now)
                if n == 0:
                    self._wake.wait(max(0.0, pacer.wake_at() - now))  # a target ends the nap
                    continue
                # a state every state_every steps of sim time, catching up or not
                n = min(n, max(1, self._state_every - since_state))
            if self.view is None:
                sim.step(n)
            else:  # one sample per 1 kHz step; the view's thread batches and sends them
                for _ in range(n):
                    sim.step(1)
                    self.view.add_sim(sim)
            pacer.ran(n)
            since_state += n
            if since_state >= self._state_every:
                self._publish_state()
                since_state = 0
            now = time.monotonic()
            if now - health_wall >= self._health_period_s:
                window_s = now - health_wall
                rtf = (pacer.steps - health_steps) * sim.dt / window_s
                self._publish_health(rtf, pacer, now - wall0)
                health_wall, health_steps = now, pacer.steps

    def state(self) -> RobotState:
        return self._with_counts(self.sim.state())

    def _publish_state(self) -> None:
        self._state_pub.put(encode_state(self.state()))
        self.states_sent += 1

    def close(self) -> None:
        """Stop taking targets, hold, report a last state, then leave."""
        self._sub.undeclare()
        self.sim.hold()
        self._state_pub.put(encode_state(self.state()))
        for q in self._cmds.values():
            q.undeclare()
        self._token.undeclare()
        self._health_pub.undeclare()
        self._state_pub.undeclare()

    def _on_target(self, sample: zenoh.Sample) -> None:
        t_recv = time.monotonic()
        with self._lock:
            passed = self._bucket.take(t_recv)
            if not passed:
                self.shed += 1
        if not passed:
            time.sleep(SHED_PAUSE_S)  # hold the callback thread: the sender is pushed back
            return
        try:
            target = decode_target(sample.payload.to_bytes())
        except ProtocolError as e:
            with self._lock:
                self.codec_rejected += 1
                self.last_reject = str(e)
            return
        with self._lock:
            self.received += 1
            first = not self._inbox
            if len(self._inbox) >= INBOX_MAX:
                self._inbox.popleft()
                self.inbox_dropped += 1
            self._inbox.append((target, t_recv))
        if first:  # the loop wakes for the first target since it drained, not for each one
            self._wake.set()

    def _drain(self) -> bool:
        """Submit what arrived (at most DRAIN_MAX a pass: a pass stays short under load),
        each stamped with its receive time on the sim clock: as old as it is on the wall
        clock, so a target that waited out a stall is judged stale."""
        with self._lock:
            if not self._inbox:
                return False
            inbox = self._inbox
            batch = [inbox.popleft() for _ in range(min(len(inbox), DRAIN_MAX))]
        now, t_sim = time.monotonic(), self.sim.t
        accepted = [self.sim.submit(target, t_sim - (now - t_recv)) for target, t_recv in batch]
        return any(accepted)

    def _with_counts(self, s: RobotState) -> RobotState:
        with self._lock:
            rejected, dropped = self.codec_rejected, self.inbox_dropped + self.shed
        return dataclasses.replace(s, rejected=s.rejected + rejected, dropped=s.dropped + dropped)

    def _serve_commands(self) -> None:
        for verb, queryable in self._cmds.items():
            query = queryable.try_recv()
            while query is not None:
                self._answer(verb, query)
                query = queryable.try_recv()

    def _answer(self, verb: str, query: zenoh.Query) -> None:
        try:
            request = _request(query)
            if verb == "reset":
                obj, yaw = request.get("object"), request.get("object_yaw_rad", 0.0)
                if isinstance(yaw, bool) or not isinstance(yaw, int | float):
                    raise ProtocolError("object_yaw_rad: expected a number")
                self.sim.reset(object_pos=None if obj is None else _vec3(obj, "object"),
                               object_yaw_rad=float(yaw))
                with self._lock:  # the sim's counters restart with the scene; so do these
                    self.codec_rejected = self.inbox_dropped = self.shed = 0
            elif verb == "hold":
                self.sim.hold()
            else:
                armed = verb == "arm"
                if armed == self.sim.state().disarmed:  # a change: said where its operator looks
                    log.warning("robot %s %s by a command; %s", self.keys.robot, verb + "ed",
                                RELEASE if armed else "every target is dropped until `arm`")
                self.sim.arm(armed)
                self._keep(armed)
            s = self.sim.state()
            reply = {
                "ok": True, "verb": verb, "t": s.t, "armed": not s.disarmed,
                "ee_position": s.ee_position.tolist(),
                "object": np.asarray(self.sim.object_position()).tolist(),
                "object_quat": np.asarray(self.sim.object_pose()[3:]).tolist(),
            }
            query.reply(query.key_expr, json.dumps(reply))
            self.commands_answered += 1
        except (LfdError, ValueError) as e:
            query.reply_err(json.dumps({"ok": False, "verb": verb, "error": str(e)}))
            self.commands_rejected += 1

    def _keep(self, armed: bool) -> None:
        """Write or remove the latch. A disarm that cannot be kept still holds the arm now;
        the operator is told it will not survive a restart."""
        if self._latch is None:
            return
        try:
            if armed:
                self._latch.unlink(missing_ok=True)
            elif not self._latch.exists():
                self._latch.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_json(self._latch, {"robot": self.keys.robot,
                                                "disarmed_at": time.time()})
        except OSError as e:
            now, restarted = ("armed", "disarmed") if armed else ("disarmed", "armed")
            log.error("robot %s: cannot %s the stop's latch %s (%s): %s now, but a restarted "
                      "sim starts %s", self.keys.robot, "remove" if armed else "write",
                      self._latch, e.strerror or e, now, restarted)

    def _publish_health(self, rtf: float, pacer: Pacer, uptime_s: float) -> None:
        s = self.state()
        with self._lock:
            received, codec_rejected, last_reject, shed = (
                self.received, self.codec_rejected, self.last_reject, self.shed,
            )
        health = {
            "node": "sim", "robot": self.keys.robot, "t": s.t, "uptime_s": uptime_s,
            "rtf": rtf, "rtf_total": pacer.sim_time_s / uptime_s if uptime_s > 0 else 0.0,
            "fast": self.fast, "steps": pacer.steps, "skipped_steps": pacer.skipped,
            "states_sent": self.states_sent, "targets_received": received,
            "accepted": s.accepted, "rejected": s.rejected, "rejected_codec": codec_rejected,
            "dropped": s.dropped, "inbox_dropped": self.inbox_dropped, "shed": shed,
            "armed": not s.disarmed, "last_seq": s.last_seq, "stream": s.stream,
            "dropped_other_stream": self.sim.gate.other_stream,
            "dropped_disarmed": self.sim.gate.disarmed, "last_reject": last_reject,
            "waiting_for_pause": self.sim.gate.waiting(self.sim.t),
            "dropped_until_pause": self.sim.gate.until_pause,
            "tilt_clamped": self.sim.tilt_clamped,
            "commands_answered": self.commands_answered,
            "commands_rejected": self.commands_rejected,
        }
        self._health_pub.put(json.dumps(health))


def _request(query: zenoh.Query) -> dict:
    payload = query.payload
    if payload is None or len(payload) == 0:
        return {}
    try:
        value = json.loads(payload.to_bytes())
    except ValueError:
        raise ProtocolError("request is not JSON") from None
    if not isinstance(value, dict):
        raise ProtocolError("request is not a JSON object")
    return value


def _vec3(value: object, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ProtocolError(f"{name}: expected [x, y, z]") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ProtocolError(f"{name}: expected three finite numbers [x, y, z]")
    return v
