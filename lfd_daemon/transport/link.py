"""The daemon's side of one robot over Zenoh (shell): targets out, states in, commands.

Zenoh calls back on its own threads. A state is decoded and validated there and kept as the
latest (a reader wants the newest state, never a backlog), and a thread can wait for a
condition on it. Malformed states are counted, never raised in Zenoh's thread. A `LinkWatch`
follows the states' arrival: the shell polls it for a loss, a state ends it (both logged). A
`StreamWatch` follows the stream id they echo: a robot that follows another daemon's
targets, not ours, is logged too. Every target goes out with this link's stream id, random
per link, so the sim follows one daemon at a time.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from lfd_daemon.contracts import LinkFigures
from lfd_daemon.errors import DeviceError, ProtocolError
from lfd_daemon.messages import RobotState, Target
from lfd_daemon.transport.codec import decode_state, encode_target
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.linkwatch import LinkWatch, StreamWatch

log = logging.getLogger(__name__)
LINK_LOST_AFTER_S = 0.5  # the sim publishes 250 states a second by default
OTHER_STREAM_AFTER_S = 1.0  # far longer than the sim takes to adopt a new stream


class RobotLink:
    """Publish targets to `<prefix>/<robot>/target`, follow `/state`, call `/cmd/<verb>`."""

    def __init__(self, session: zenoh.Session, keys: Keys,
                 on_state: Callable[[RobotState, float], None] | None = None) -> None:
        """`on_state(state, t_recv)`: every valid state, on Zenoh's thread (keep it short)."""
        self._session = session
        self._on_state_cb = on_state
        self.keys = keys
        self._cond = threading.Condition()
        self._state: RobotState | None = None
        self._t_state: float = float("nan")
        self.bad_states = 0
        self.states = 0
        self._watch = LinkWatch(LINK_LOST_AFTER_S)
        self.stream_id = secrets.randbits(32) or 1  # 0 is v1's unnamed stream
        self._stream = StreamWatch(OTHER_STREAM_AFTER_S)
        self._t_sent = -math.inf  # our newest target, for the StreamWatch
        self._disarmed: bool | None = None  # as the newest state said: a change is logged
        # armed again after a stop, the robot's accepted count then: until it changes the sim
        # waits for the targets to pause (TargetGate.arm)
        self._released_at: int | None = None
        # DROP + express: a late target is worth less than the next one; never queue behind
        self._pub = session.declare_publisher(
            keys.target, congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME, express=True,
        )
        self._sub = session.declare_subscriber(keys.state, self._on_state)

    def __enter__(self) -> RobotLink:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()

    def send(self, target: Target) -> None:
        """Encode as this link's stream (validating first: ProtocolError for a bad target) and
        publish."""
        self._pub.put(encode_target(dataclasses.replace(target, stream=self.stream_id)))
        with self._cond:
            self._t_sent = time.monotonic()

    def latest(self) -> tuple[RobotState | None, float]:
        """The newest state and its local receive time (time.monotonic)."""
        with self._cond:
            return self._state, self._t_state

    def poll_link(self) -> None:
        """Log a loss of the robot's states once it lasts `LINK_LOST_AFTER_S` (call often)."""
        with self._cond:
            lost = self._watch.poll(time.monotonic())
        if lost:
            log.warning("robot link lost: no state on %s for %g s", self.keys.state,
                        LINK_LOST_AFTER_S)

    @property
    def other_stream(self) -> bool:
        """Whether the robot follows another stream of targets than ours now."""
        with self._cond:
            return self._stream.on

    @property
    def waiting_for_pause(self) -> bool:
        """Armed again after a stop, and the robot has taken no target since."""
        with self._cond:
            return self._released_at is not None

    def check_followed(self) -> None:
        """DeviceError when the robot is disarmed, or has followed another stream than ours
        for `OTHER_STREAM_AFTER_S` while we sent: for a command whose targets must be
        executed, not merely offered."""
        with self._cond:
            on, state = self._stream.on, self._state
        followed = state.stream if state is not None else 0
        if state is not None and state.disarmed:
            raise DeviceError(f"robot {self.keys.robot} is disarmed: it drops every target "
                              "until `lfd-daemon robot arm`")
        if on:
            raise DeviceError(f"robot {self.keys.robot} follows another stream of targets "
                              f"(id {followed}, ours {self.stream_id}) and drops ours: "
                              "another daemon drives it")

    def link_figures(self) -> LinkFigures:
        with self._cond:
            t = time.monotonic()
            n, s = self._stream.figures(t)
            return dataclasses.replace(self._watch.figures(t), other_stream=n, other_stream_s=s)

    def wait_for(
        self, pred: Callable[[RobotState], bool], timeout_s: float
    ) -> tuple[RobotState, float]:
        """Block until a state satisfies `pred`; DeviceError after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._state is None or not pred(self._state):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceError(
                        f"no matching state on {self.keys.state} within {timeout_s:g} s"
                    )
                self._cond.wait(left)
            return self._state, self._t_state

    def command(self, verb: str, request: dict[str, Any], timeout_s: float = 2.0) -> dict:
        """Call `<prefix>/<robot>/cmd/<verb>` with a JSON request; the JSON reply.

        DeviceError when nobody answers, ProtocolError when the sim answers with an error.
        """
        key = self.keys.cmd(verb)
        replies = self._session.get(key, payload=json.dumps(request), timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return _json(reply.ok.payload.to_bytes(), key)
            err = _json(reply.err.payload.to_bytes(), key)
            raise ProtocolError(f"{key}: {err.get('error', err)}")
        raise DeviceError(f"no reply from {key} within {timeout_s:g} s (is the sim running?)")

    def _on_state(self, sample: zenoh.Sample) -> None:
        t_recv = time.monotonic()
        try:
            state = decode_state(sample.payload.to_bytes())
        except ProtocolError:
            with self._cond:
                self.bad_states += 1
            return
        with self._cond:
            self._state, self._t_state = state, t_recv
            self.states += 1
            gap = self._watch.state(t_recv)
            change = self._stream.state(state.stream == self.stream_id, self._t_sent, t_recv)
            arming = self._disarmed is not None and state.disarmed != self._disarmed
            self._disarmed = state.disarmed
            if state.disarmed:
                self._released_at = None
            elif arming:
                self._released_at = state.accepted
            elif self._released_at is not None and state.accepted > self._released_at:
                self._released_at = None  # it took a target: the wait is over
            elif self._released_at is not None:
                self._released_at = state.accepted  # a reset zeroes the count; it still waits
            self._cond.notify_all()
        if arming:
            log.warning("robot %s %s", self.keys.robot,
                        "disarmed: it drops every target until `lfd-daemon robot arm`"
                        if state.disarmed else "armed: it takes targets again once they "
                        "pause (a teleop hand out of view and back)")
        if gap is not None:
            log.warning("robot link back: %.2f s without states on %s", gap, self.keys.state)
        if change is not None and change.began:
            log.warning("robot %s follows another stream of targets (id %d, ours %d); ours "
                        "are dropped (another daemon driving it?)", self.keys.robot,
                        state.stream, self.stream_id)
        elif change is not None:
            log.warning("robot %s: our targets were dropped for another stream's for %.1f s",
                        self.keys.robot, change.s)
        if self._on_state_cb is not None:
            self._on_state_cb(state, t_recv)


def node_alive(session: zenoh.Session, keys: Keys, node: str, timeout_s: float = 1.0) -> bool:
    """Whether a liveliness token `<prefix>/health/<node>` exists (e.g. a running sim)."""
    replies = session.liveliness().get(keys.health(node), timeout=timeout_s)
    return any(r.ok is not None for r in replies)


def wait_alive(session: zenoh.Session, keys: Keys, node: str, timeout_s: float) -> bool:
    """Poll `node_alive` until it holds or `timeout_s` passes (connecting takes a moment)."""
    deadline = time.monotonic() + timeout_s
    while True:
        if node_alive(session, keys, node, timeout_s=min(0.5, timeout_s)):
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def _json(raw: bytes, key: str) -> dict:
    try:
        value = json.loads(raw)
    except ValueError:
        raise ProtocolError(f"{key}: reply is not JSON") from None
    if not isinstance(value, dict):
        raise ProtocolError(f"{key}: reply is not a JSON object")
    return value
