"""The sim's Zenoh node on one real in-process session: receive-time staleness and counting."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from lfd_daemon.config import RobotConfig, ZenohConfig
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.node import SimNode
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.robot.sim import PandaSim
from lfd_daemon.transport.codec import encode_target
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.session import open_session, session_config

KEYS = Keys("lfdtest", "panda")


@pytest.fixture
def node():
    zcfg = session_config(ZenohConfig(), "sim", listen=[free_tcp_endpoint()])
    with open_session(zcfg) as session:
        n = SimNode(PandaSim(RobotConfig()), session, KEYS, state_hz=250.0, health_hz=1.0)
        yield n, session
        n.close()


def _put(session, seq: int, pos: np.ndarray) -> None:
    session.put(KEYS.target, encode_target(Target(
        seq=seq, t_sent=time.monotonic(), kind=TargetKind.POSE, position=pos,
        quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]), velocity=np.zeros(3), gripper_width=math.nan,
    )))


def _wait_received(n: SimNode, count: int) -> None:
    deadline = time.monotonic() + 2.0
    while n.received + n.codec_rejected < count:
        assert time.monotonic() < deadline, "the subscriber never got the sample"
        time.sleep(0.001)


def _one_iteration(n: SimNode) -> None:
    calls = iter([False, True])
    n.run(lambda: next(calls))


def test_a_target_that_waited_out_a_stall_is_dropped_as_stale(node) -> None:
    n, session = node
    x0 = n.sim.state().ee_position
    _put(session, 1, x0 + [0.05, 0.0, 0.0])
    _wait_received(n, 1)
    time.sleep(RobotConfig().max_target_age_s + 0.05)  # the loop "stalls": nobody drains
    _one_iteration(n)
    s = n.state()
    assert (s.accepted, s.dropped, s.last_seq) == (0, 1, 0)
    _put(session, 2, x0 + [0.05, 0.0, 0.0])  # fresh: accepted, and echoed at once
    _wait_received(n, 2)
    _one_iteration(n)
    s = n.state()
    assert (s.accepted, s.dropped, s.last_seq) == (1, 1, 2)


def test_undecodable_payloads_are_counted_in_the_state(node) -> None:
    n, session = node
    for junk in (b"", b"\x01" * 111, b"\x03" + bytes(111)):
        session.put(KEYS.target, junk)
    _wait_received(n, 3)
    s = n.state()
    assert s.rejected == 3 and n.received == 0
    assert "wrong" in n.last_reject
