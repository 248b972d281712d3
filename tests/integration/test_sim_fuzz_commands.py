"""Fuzzed requests on the sim's command keys (cmd/reset, hold, arm, disarm), over Zenoh from
another process: every query is answered, every rejection is counted, the sim lives on and its
TCP stays in the workspace box (+ 2 mm)."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import zenoh

from lfd_daemon.config import RobotConfig, ZenohConfig
from lfd_daemon.robot.node import VERBS
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport import codec
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import wait_alive
from lfd_daemon.transport.session import open_session, session_config

IN_FLIGHT = 64


def _payload(rng: np.random.Generator, i: int) -> bytes | None:
    """A request body; kinds take turns. Few are valid (a reset to a real table position)."""
    nums = [1e308, -1e308, float("nan"), float("inf"), 0.0, -0.0, 1e-320, 2**63, -1, 0.5]
    kinds = (
        lambda: None,  # no payload: a valid hold, a reset to the default scene
        lambda: rng.bytes(int(rng.integers(0, 200))),  # random bytes
        lambda: json.dumps(rng.choice(nums).item()).encode(),  # a JSON number, not an object
        lambda: json.dumps([float(x) for x in rng.normal(size=3)]).encode(),  # a list
        lambda: b'{"object": ' + rng.bytes(int(rng.integers(1, 40))) + b"}",  # broken JSON
        lambda: json.dumps({"object": [float(rng.choice(nums)) for _ in range(3)]}).encode(),
        lambda: json.dumps({"object": [float(x) for x in rng.normal(size=int(
            rng.integers(0, 6)))]}).encode(),  # wrong lengths
        lambda: json.dumps({"object": "here"}).encode(),
        lambda: json.dumps({"object": {"x": 1}}).encode(),
        lambda: b"NaN",
        lambda: b'{"object": [NaN, Infinity, -Infinity]}',  # Python's JSON extensions
        lambda: json.dumps({"object": [0.5, 0.0, 1e6]}).encode(),  # finite, far off the table
        lambda: json.dumps({"object": [0.45 + 0.1 * rng.random(), 0.2 * rng.random() - 0.1,
                                       0.02]}).encode(),  # valid
        lambda: json.dumps({"object": [0.5, 0.0], "extra": [1] * 100}).encode(),  # valid xy
        lambda: json.dumps({"object": [0.5, 0.0, 0.02],  # a box turned by any number
                            "object_yaw_rad": rng.choice(nums).item()}).encode(),
        lambda: json.dumps({"object": [0.5, 0.0, 0.02],
                            "object_yaw_rad": ["north", True, None, [1.0]][i % 4]}).encode(),
        lambda: json.dumps({"object": [0.5, 0.0, 0.02],
                            "object_yaw_rad": float(rng.uniform(-3.0, 3.0))}).encode(),  # valid
    )
    return kinds[i % len(kinds)]()


def _fuzz(n_per_key: int, figures) -> None:
    rng = np.random.default_rng(12)
    box_lo = np.asarray(RobotConfig().workspace_min_m)
    box_hi = np.asarray(RobotConfig().workspace_max_m)
    ep = free_tcp_endpoint()
    keys = Keys()
    with SimProcess(listen=ep) as sim, open_session(
        session_config(ZenohConfig(connect=(ep,)), "node")
    ) as session:
        assert wait_alive(session, keys, "sim", timeout_s=5.0)
        health: list[dict] = []
        outside = [0.0]
        n_states = [0]

        def on_state(s: zenoh.Sample) -> None:
            x = codec.decode_state(s.payload.to_bytes()).ee_position
            outside[0] = max(outside[0], float(np.max(np.maximum(box_lo - x, x - box_hi))))
            n_states[0] += 1

        session.declare_subscriber(keys.state, on_state)
        session.declare_subscriber(keys.health("sim"),
                                   lambda s: health.append(json.loads(s.payload.to_bytes())))
        window = threading.Semaphore(IN_FLIGHT)
        lock = threading.Lock()
        counts = {"ok": 0, "err": 0, "queries": 0}

        def on_reply(reply: zenoh.Reply) -> None:
            with lock:
                counts["ok" if reply.ok is not None else "err"] += 1

        t0 = time.monotonic()
        for verb in VERBS:
            for i in range(n_per_key):
                window.acquire()
                payload = _payload(rng, i)
                counts["queries"] += 1
                session.get(keys.cmd(verb), zenoh.handlers.Callback(on_reply, window.release),
                            payload=payload, timeout=10.0)
        for _ in range(IN_FLIGHT):  # every query finished
            assert window.acquire(timeout=15.0)
        elapsed = time.monotonic() - t0
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and (not health or health[-1]["commands_answered"]
                                               + health[-1]["commands_rejected"]
                                               < counts["queries"]):
            time.sleep(0.1)
        h = health[-1]
        figures.record("queries", counts["queries"], "", f"{n_per_key} per key")
        figures.record("query_rate", counts["queries"] / elapsed, "1/s")
        figures.record("rejected", h["commands_rejected"], "", f"== {counts['err']} error replies")
        figures.record("tcp_outside_box_max", outside[0] * 1e3, "mm", "<= 2")
        assert counts["ok"] + counts["err"] == counts["queries"]  # every query answered
        assert h["commands_rejected"] == counts["err"] > 0  # and every rejection counted
        assert h["commands_answered"] == counts["ok"] > 0
        assert n_states[0] > 0 and outside[0] <= 0.002  # TCP within the box + 2 mm throughout
        assert sim.proc.poll() is None  # alive
        assert sim.stop() == 0


@pytest.mark.timeout(120)
def test_fuzzed_commands_are_answered_and_counted(figures) -> None:
    _fuzz(10_000, figures)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_fuzzed_commands_are_answered_and_counted_100k(figures) -> None:
    _fuzz(100_000, figures)
