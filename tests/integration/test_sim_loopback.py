"""`lfd-daemon sim` in a child process, driven over Zenoh on loopback from this process."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from lfd_daemon.config import ZenohConfig
from lfd_daemon.errors import ProtocolError
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import sigint_not_ignored

DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _pose(seq: int, pos: np.ndarray, vel: np.ndarray) -> Target:
    return Target(
        seq=seq, t_sent=time.monotonic(), kind=TargetKind.POSE, position=pos, quat_wxyz=DOWN,
        velocity=vel, gripper_width=math.nan,
    )


def _min_jerk(s: float) -> tuple[float, float]:
    """Position and d/ds of the minimum-jerk profile on s in [0, 1]."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


@pytest.mark.timeout(60)
def test_targets_in_states_out_latency_and_commands(figures) -> None:
    ep = free_tcp_endpoint()
    with SimProcess(listen=ep) as sim:
        assert re.fullmatch(r"lfd-daemon sim: ready on tcp/127\.0\.0\.1:\d+ robot=panda",
                            sim.ready_line)
        keys = Keys()
        zc = ZenohConfig(connect=(ep,))
        with open_session(session_config(zc, "node")) as session, RobotLink(session, keys) as link:
            assert wait_alive(session, keys, "sim", timeout_s=5.0)
            health: list[dict] = []
            session.declare_subscriber(
                keys.health("sim"), lambda s: health.append(json.loads(s.payload.to_bytes()))
            )
            reply = link.command("reset", {"object": [0.55, 0.1, 0.02]})
            assert reply["ok"] and reply["verb"] == "reset"
            np.testing.assert_allclose(reply["object"], [0.55, 0.1, 0.02], atol=1e-9)
            with pytest.raises(ProtocolError, match="object"):
                link.command("reset", {"object": [1.0, "x"]})

            # states flow at the configured rate without any target
            n0 = link.states
            t0 = time.monotonic()
            link.wait_for(lambda s: link.states >= n0 + 100, timeout_s=3.0)
            state_hz = 100 / (time.monotonic() - t0)
            figures.record("state_rate", state_hz, "Hz", ">= 150")
            assert state_hz >= 150

            # a 0.15 m minimum-jerk move at 30 Hz, each target's seq awaited in the states
            start, _ = link.latest()
            p0 = start.ee_position.copy()
            goal = p0 + np.array([0.1, 0.1, -0.05])
            T = 1.0
            latencies = []
            for i in range(1, round(T * 30) + 1):
                s = i / (T * 30)
                f, df = _min_jerk(s)
                t_send = time.monotonic()
                link.send(_pose(i, p0 + f * (goal - p0), df / T * (goal - p0)))
                _, t_echo = link.wait_for(lambda st, i=i: st.last_seq >= i, timeout_s=1.0)
                latencies.append(t_echo - t_send)
                time.sleep(max(0.0, t_send + 1 / 30 - time.monotonic()))
            lat_ms = np.asarray(latencies) * 1e3
            # every seq came back; the median is the loop's own figure, the tail is whatever
            # else this shared machine runs (the benchmark measures the transport alone)
            figures.record("target_to_echo_p50", np.percentile(lat_ms, 50), "ms", "<= 5")
            figures.record("target_to_echo_p99", np.percentile(lat_ms, 99), "ms")
            figures.record("target_to_echo_max", lat_ms.max(), "ms", "< 1000")
            assert np.percentile(lat_ms, 50) <= 5.0
            for k in range(8):  # keep the stream alive while it settles (deadman is 200 ms)
                link.send(_pose(31 + k, goal, np.zeros(3)))
                time.sleep(1 / 30)
            end, _ = link.latest()
            err = float(np.linalg.norm(end.ee_position - goal))
            figures.record("ee_error_after_move", err * 1e3, "mm", "<= 10")
            assert err <= 0.01
            assert end.accepted == 38 and end.rejected == 0 and end.last_seq == 38

            assert link.command("hold", {})["ok"]
            link.wait_for(lambda s: len(health) > 0, timeout_s=3.0)
            # the health report carries the real-time factor; the gate on it (>= 0.95 under a
            # flood) is test_sim_hostile's, this only checks the pacing is roughly there
            figures.record("health_rtf", health[-1]["rtf"], "", "> 0.5")
            assert health[-1]["node"] == "sim" and health[-1]["rtf"] > 0.5

        # the daemon went away; a new one connects, restarts its numbering and is obeyed
        time.sleep(0.3)  # longer than the deadman: a new stream may start again at seq 1
        with open_session(session_config(zc, "node")) as session, RobotLink(session, keys) as link:
            assert wait_alive(session, keys, "sim", timeout_s=5.0)
            before, _ = link.wait_for(lambda s: True, timeout_s=2.0)
            link.send(_pose(1, before.ee_position, np.zeros(3)))
            after, _ = link.wait_for(lambda s: s.accepted > before.accepted, timeout_s=2.0)
            assert after.last_seq == 1
        assert sim.stop() == 0


@pytest.mark.timeout(60)
def test_fast_mode_runs_ahead_of_the_clock_and_sigint_stops_it(figures) -> None:
    ep = free_tcp_endpoint()
    with sigint_not_ignored(), SimProcess(listen=ep, fast=True, robot="fr3") as sim:
        assert sim.ready_line.endswith("robot=fr3")
        keys = Keys("lfd", "fr3")
        with open_session(session_config(ZenohConfig(connect=(ep,)), "node")) as session:
            got = threading.Event()
            health: list[dict] = []

            def on_health(sample) -> None:
                health.append(json.loads(sample.payload.to_bytes()))
                got.set()

            session.declare_subscriber(keys.health("sim"), on_health)
            assert got.wait(5.0)
        rtf = health[-1]["rtf"]
        figures.record("fast_rtf", rtf, "x real time", "> 1.5")
        assert health[-1]["fast"] and rtf > 1.5
        sim.proc.send_signal(2)  # SIGINT to the sim itself
        assert sim.proc.wait(10) == 0


@pytest.mark.timeout(60)
def test_bad_usage_is_one_line_and_status_2(tmp_path) -> None:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[robot]\nworkspace_min_m = [0.7, 0.0, 0.0]\n")
    for argv, reason in [
        (["--listen", "foo"], "zenoh: Endpoints must be of the form"),
        (["--config", str(bad_toml)], "robot.workspace_min_m [0.7, 0.0, 0.0] must be below"),
    ]:
        r = subprocess.run([sys.executable, "-m", "lfd_daemon", "sim", *argv],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("lfd-daemon: error: " + reason)
    bad_robot = subprocess.run(
        [sys.executable, "-m", "lfd_daemon", "sim", "--robot", "pan/da"],
        capture_output=True, text=True, timeout=30,
    )
    assert bad_robot.returncode == 2
    assert bad_robot.stderr.strip().splitlines() == [
        "lfd-daemon: error: robot name 'pan/da': must be one key chunk, without /"
    ]
    ep = free_tcp_endpoint()
    with SimProcess(listen=ep):
        taken = subprocess.run(
            [sys.executable, "-m", "lfd_daemon", "sim", "--listen", ep],
            capture_output=True, text=True, timeout=30,
        )
    assert taken.returncode == 69  # unavailable now: a service retries it
    lines = taken.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot open the Zenoh session" in lines[0]
    assert "Address already in use" in lines[0]
