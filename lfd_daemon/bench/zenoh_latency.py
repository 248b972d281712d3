"""Zenoh latency between two processes on loopback (ms: median, range, and p99).

- `zenoh_*`: the transport alone. A child process (`python -m lfd_daemon.bench.zenoh_latency
  ENDPOINT`) echoes every 112-byte target payload; one-way latency is its receive time minus
  the send time (both processes read the same CLOCK_MONOTONIC), round trip is measured here.
- `target_to_state_*`: the system's figure, from `lfd-daemon sim` in a child process: a
  target is sent and timed until a state echoing its sequence number arrives (DESIGN.md);
  its reference is the transport's round trip.
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh

from lfd_daemon.bench.figures import Figure, with_p99
from lfd_daemon.config import ZenohConfig
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.codec import TARGET_SIZE, encode_target
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session, session_config

PING, PONG = "lfd/bench/ping", "lfd/bench/pong"
READY = "lfd-daemon bench echo: ready"
N_PING = 2000
N_TARGETS = 300
_STAMP = struct.Struct("<d")  # the echo appends its receive time


def _target(seq: int) -> Target:
    return Target(seq=seq, t_sent=time.monotonic(), kind=TargetKind.POSE,
                  position=np.array([0.35, 0.0, 0.45]), quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]),
                  velocity=np.zeros(3), gripper_width=math.nan)


def _zenoh_ping(session: zenoh.Session) -> list[Figure]:
    got = threading.Event()
    reply: list[bytes] = []

    def on_pong(sample: zenoh.Sample) -> None:
        reply.append(sample.payload.to_bytes())
        got.set()

    sub = session.declare_subscriber(PONG, on_pong)
    pub = session.declare_publisher(PING, congestion_control=zenoh.CongestionControl.DROP,
                                    priority=zenoh.Priority.REAL_TIME, express=True)
    rtt, one_way = [], []
    deadline = time.monotonic() + 10.0
    while not reply and time.monotonic() < deadline:  # the route is up once one comes back
        pub.put(encode_target(_target(0)))
        got.wait(0.05)
    for i in range(1, N_PING + 1):
        got.clear()
        reply.clear()
        payload = encode_target(_target(i))
        t0 = time.monotonic()
        pub.put(payload)
        if not got.wait(1.0):
            continue
        t1 = time.monotonic()
        back = reply[-1]
        if back[:TARGET_SIZE] != payload:
            continue
        t_recv = _STAMP.unpack_from(back, TARGET_SIZE)[0]
        rtt.append((t1 - t0) * 1e3)
        one_way.append((t_recv - t0) * 1e3)
    sub.undeclare()
    pub.undeclare()
    return [*with_p99("zenoh_rtt", rtt), *with_p99("zenoh_one_way", one_way),
            Figure.of("zenoh_lost", "", [float(N_PING - len(rtt))])]


def _target_to_state(endpoint: str, rtt: Figure | None) -> list[Figure]:
    keys = Keys()
    with SimProcess(listen=endpoint) as _sim, open_session(
        session_config(ZenohConfig(connect=(endpoint,)), "node")
    ) as session, RobotLink(session, keys) as link:
        if not wait_alive(session, keys, "sim", timeout_s=10.0):
            return []
        link.wait_for(lambda s: True, timeout_s=5.0)
        lat = []
        for i in range(1, N_TARGETS + 1):
            t0 = time.monotonic()
            link.send(_target(i))
            _, t1 = link.wait_for(lambda s, i=i: s.last_seq >= i, timeout_s=1.0)
            lat.append((t1 - t0) * 1e3)
            time.sleep(max(0.0, t0 + 0.01 - time.monotonic()))  # 100 Hz
    return with_p99("target_to_state", lat, rtt)


def run_benchmarks() -> list[Figure]:
    endpoint = free_tcp_endpoint()
    child = subprocess.Popen([sys.executable, "-m", __name__, endpoint], stdout=subprocess.PIPE,
                             text=True)
    try:
        line = child.stdout.readline() if child.stdout else ""
        if not line.startswith(READY):
            return []
        with open_session(session_config(ZenohConfig(connect=(endpoint,)), "node")) as session:
            res = _zenoh_ping(session)
    finally:
        child.terminate()
        child.wait(10.0)
    rtt = next((f for f in res if f.name == "zenoh_rtt_ms"), None)
    return res + _target_to_state(free_tcp_endpoint(), rtt)


def _echo(endpoint: str) -> None:
    """Listen on endpoint; send every ping back with this process's receive time appended."""
    with open_session(session_config(ZenohConfig(), "sim", listen=[endpoint])) as session:
        pub = session.declare_publisher(PONG, congestion_control=zenoh.CongestionControl.DROP,
                                        priority=zenoh.Priority.REAL_TIME, express=True)

        def on_ping(sample: zenoh.Sample) -> None:
            t_recv = time.monotonic()
            pub.put(sample.payload.to_bytes() + _STAMP.pack(t_recv))

        session.declare_subscriber(PING, on_ping)
        print(READY, flush=True)
        threading.Event().wait()  # until SIGTERM


if __name__ == "__main__":
    _echo(sys.argv[1])
