"""An unthrottled flood on the target key, from another process over loopback Zenoh: the sim's
callback sheds it (dropped and counted) and the 1 kHz loop keeps real time in every window."""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lfd_daemon.config import ZenohConfig
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session, session_config

BASELINE_S = 2.0
FLOOD_S = 4.0
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
SEQ0 = 10**6

# well-formed targets (they pass the codec and reach the robot's gate: the costly kind), at
# a pose in the box, seq counting up from 1 as a second sender's would; as fast as it can,
# its publisher dropping what its link does not take
FLOODER = textwrap.dedent("""
    import sys, time
    import zenoh
    from lfd_daemon.config import ZenohConfig
    from lfd_daemon.transport import codec
    from lfd_daemon.transport.keys import Keys
    from lfd_daemon.transport.session import open_session, session_config
    ep, delay, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    with open_session(session_config(ZenohConfig(connect=(ep,)), "node")) as s:
        pub = s.declare_publisher(Keys().target, congestion_control=zenoh.CongestionControl.DROP)
        time.sleep(delay)
        print("start", flush=True)
        n, t_end = 0, time.monotonic() + seconds
        while time.monotonic() < t_end:
            for _ in range(100):
                n += 1
                pub.put(codec._TARGET.pack(1, 1, 0, 0, n, 1.0, 0.45, 0.0, 0.3, 0.0, 1.0, 0.0,
                                           0.0, 0.0, 0.0, 0.0, float("nan")))
        print(n, flush=True)
""")


def _lowest_cpu() -> None:
    """Run the flooder at the lowest CPU priority. With autogroup scheduling (most desktop
    kernels) a nice value only counts within its session's group; the sim has a session of
    its own, so a merely niced flooder took half of a contended core from it (RTF 0.04-0.8 on
    one core). Its own session, at the group's lowest weight, takes only idle time."""
    os.nice(19)
    # no autogroup: the nice value is enough
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as f:
        f.write("19")


@pytest.mark.timeout(60)
def test_an_unthrottled_flood_is_shed_and_the_loop_keeps_real_time(figures) -> None:
    """Health windows (1 s each) before the flood are the baseline of this machine; the ones
    that end during the flood or within a second after it must each keep RTF ≥ 0.95 (the old
    1024-deep inbox let the loop fall to 0.05)."""
    ep = free_tcp_endpoint()
    keys = Keys()
    with SimProcess(listen=ep) as sim, open_session(
        session_config(ZenohConfig(connect=(ep,)), "node")
    ) as session, RobotLink(session, keys) as link:
        assert wait_alive(session, keys, "sim", timeout_s=5.0)
        health: list[tuple[float, dict]] = []
        session.declare_subscriber(keys.health("sim"), lambda s: health.append(
            (time.monotonic(), json.loads(s.payload.to_bytes()))))
        start, _ = link.wait_for(lambda s: True, timeout_s=2.0)
        # a flood comes over the network, not from a process competing for the sim's cores
        flooder = subprocess.Popen(
            [sys.executable, "-c", FLOODER, ep, str(BASELINE_S), str(FLOOD_S)],
            stdout=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_lowest_cpu)
        assert flooder.stdout.readline().strip() == "start"
        t_flood = time.monotonic()
        # the legitimate stream all along: 30 Hz targets holding the start pose
        seq, t_end = SEQ0, t_flood + FLOOD_S + 1.5
        while time.monotonic() < t_end:
            seq += 1
            link.send(Target(seq, time.monotonic(), TargetKind.POSE, start.ee_position, DOWN,
                             np.zeros(3), math.nan))
            time.sleep(1 / 30)
        out, _ = flooder.communicate(timeout=10)
        sent = int(out.split()[-1])
        time.sleep(1.2)
        before = [h["rtf"] for t, h in health if t < t_flood]
        during = [h["rtf"] for t, h in health if t_flood + 0.1 < t < t_flood + FLOOD_S + 1.0]
        last = health[-1][1]
        figures.record("flood_sent", sent, "msg")
        figures.record("flood_shed", last.get("shed", 0), "msg")
        figures.record("flood_judged", last["targets_received"], "msg")
        figures.record("rtf_min_1s_window_before", min(before, default=math.nan), "")
        figures.record("rtf_min_1s_window_flood", min(during), "", ">= 0.95")
        assert len(during) >= FLOOD_S
        assert min(during) >= 0.95, f"during the flood {during}, before it {before}"
        assert last["shed"] > 0  # it was a flood, and shedding counted it
        # what reached the sim is accounted for: shed, or judged by the robot's gate
        assert last["shed"] + last["targets_received"] <= sent + seq - SEQ0
        assert last["dropped"] >= last["shed"]
        assert sim.stop() == 0
