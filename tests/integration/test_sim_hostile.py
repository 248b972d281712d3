"""Hostile input on the target key: 10,000 malformed payloads (100,000 in the slow set) at
1250 a second, valid ones too: every one rejected and counted, the arm unharmed."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest
import zenoh

from lfd_daemon.config import RobotConfig, ZenohConfig
from lfd_daemon.errors import ProtocolError
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport import codec
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session, session_config

RATE_HZ = 800.0  # hostile payloads a second, below the sim's shedding rate (1000/s)
DOWN = (0.0, 1.0, 0.0, 0.0)


def _wire(seq: int, pos=(0.5, 0.0, 0.3), quat=DOWN, vel=(0.0, 0.0, 0.0), width=math.nan,
          version=1, kind=TargetKind.POSE, flags=0, reserved=0, t=1.0) -> bytes:
    return codec._TARGET.pack(version, kind, flags, reserved, seq, t, *pos, *quat, *vel, width)


def _hostile(rng: np.random.Generator, i: int) -> bytes:
    """One malformed payload; the kinds take turns. Each must be rejected, by codec or sim."""
    good = _wire(int(rng.integers(1, 2**63)))
    far = RobotConfig().workspace_max_m[0] + 1.0 + 3.0 * rng.random()
    kinds = (
        lambda: rng.bytes(int(rng.integers(0, 300))),  # random bytes, any length
        lambda: rng.bytes(codec.TARGET_SIZE),  # random bytes, the right length
        lambda: good[: int(rng.integers(0, codec.TARGET_SIZE))],  # truncated
        lambda: good + rng.bytes(int(rng.integers(1, 64))),  # trailing garbage
        lambda: _wire(1, version=int(rng.integers(3, 256))),  # wrong version
        lambda: _wire(1, kind=int(rng.choice([0, 4, 255]))),  # unknown kind
        lambda: _wire(1, reserved=int(rng.integers(1, 2**32))),  # v1 with reserved bits set
        lambda: _wire(1, pos=(math.nan, 0.0, 0.3)),  # NaN
        lambda: _wire(1, vel=(0.0, -math.inf, 0.0)),  # inf
        lambda: _wire(1, pos=(float(rng.choice([1e300, -1e30, 1e6])), 0.0, 0.3)),  # huge
        lambda: _wire(1, quat=tuple(rng.normal(size=4) * 3.0)),  # not a unit quaternion
        lambda: _wire(1, pos=(far, 0.0, 0.3)),  # far outside the workspace: the sim rejects
        lambda: _wire(1, pos=(0.5, 0.0, -far)),  # below the table, far: the sim rejects
        lambda: _wire(1, vel=(5.0, 0.0, 0.0)),  # faster than the sim accepts
    )
    return kinds[i % len(kinds)]()


@pytest.mark.parametrize("n_bad", [10_000, pytest.param(100_000, marks=[
    pytest.mark.slow, pytest.mark.timeout(300)])])
@pytest.mark.timeout(90)
def test_flood_of_malformed_targets_is_counted_and_harmless(n_bad: int, figures) -> None:
    rng = np.random.default_rng(6)
    cfg = RobotConfig()
    lo, hi = np.asarray(cfg.workspace_min_m), np.asarray(cfg.workspace_max_m)
    payloads = [_hostile(rng, i) for i in range(n_bad)]
    n_codec = 0  # the codec rejects all but the ones only the robot can judge
    for p in payloads:
        try:
            t = codec.decode_target(p)
        except ProtocolError:
            n_codec += 1
            continue
        assert t.velocity[0] == 5.0 or max(abs(t.position)) > 1.0
    ep = free_tcp_endpoint()
    keys = Keys()
    with SimProcess(listen=ep) as sim, open_session(
        session_config(ZenohConfig(connect=(ep,)), "node")
    ) as session, RobotLink(session, keys) as link:
        assert wait_alive(session, keys, "sim", timeout_s=5.0)
        health: list[dict] = []
        ee: list[np.ndarray] = []
        session.declare_subscriber(
            keys.health("sim"), lambda s: health.append(json.loads(s.payload.to_bytes()))
        )
        session.declare_subscriber(
            keys.state, lambda s: ee.append(codec.decode_state(s.payload.to_bytes()).ee_position)
        )
        start, _ = link.wait_for(lambda s: True, timeout_s=2.0)
        # BLOCK: every hostile sample must arrive, so the count can be exact
        bad_pub = session.declare_publisher(
            keys.target, congestion_control=zenoh.CongestionControl.BLOCK
        )

        stop = threading.Event()
        sent_valid = [0]

        def valid_stream() -> None:  # a circle of 5 cm at 100 Hz around the start pose
            c = start.ee_position + np.array([0.1, 0.0, 0.0])
            t0 = time.monotonic()
            while not stop.is_set():
                t = time.monotonic() - t0
                w = 2 * math.pi * 0.5
                pos = c + 0.05 * np.array([math.cos(w * t), math.sin(w * t), 0.0])
                vel = 0.05 * w * np.array([-math.sin(w * t), math.cos(w * t), 0.0])
                sent_valid[0] += 1
                link.send(Target(
                    seq=sent_valid[0], t_sent=time.monotonic(), kind=TargetKind.POSE,
                    position=pos, quat_wxyz=np.array(DOWN), velocity=vel,
                    gripper_width=math.nan,
                ))
                time.sleep(0.01)

        sender = threading.Thread(target=valid_stream, daemon=True)
        health_before = len(health)
        sender.start()
        t0 = time.monotonic()
        for i, p in enumerate(payloads):
            bad_pub.put(p)
            # spread the flood at RATE_HZ so the sim's real-time factor is measured under it
            ahead = t0 + (i + 1) / RATE_HZ - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
        flood_s = time.monotonic() - t0
        stop.set()
        sender.join(2.0)
        figures.record("flood_duration", flood_s, "s", f"<= {1.25 * n_bad / RATE_HZ:g}")
        figures.record("flood_rate", n_bad / flood_s, "msg/s")
        assert flood_s <= 1.25 * n_bad / RATE_HZ

        final, _ = link.wait_for(
            lambda s: s.rejected >= n_bad and s.last_seq == sent_valid[0], timeout_s=5.0
        )
        figures.record("rejected", final.rejected, "", f"== {n_bad}")
        figures.record("valid_accepted", final.accepted, "", f"of {sent_valid[0]}")
        assert final.rejected == n_bad
        assert final.accepted >= 0.95 * sent_valid[0]
        assert final.accepted + final.dropped <= sent_valid[0]

        base, windows = health[health_before], health[health_before + 1 :]  # in the flood
        assert len(windows) >= 5
        during = [h["rtf"] for h in windows]
        # sim time gained over wall time elapsed since the flood began, at every report: a
        # hiccup the pacer catches up straddles two 1 s windows (e.g. 0.92 then 1.08) but is
        # no loss of real time; steps the sim skips are lost for good and lower this
        since = [(h["t"] - base["t"]) / (h["uptime_s"] - base["uptime_s"]) for h in windows]
        figures.record("rtf_min_1s_window", min(during), "")
        figures.record("rtf_mean_during_flood", float(np.mean(during)), "")
        figures.record("rtf_min_since_flood_start", min(since), "", ">= 0.95")
        assert min(since) >= 0.95
        deadline = time.monotonic() + 3.0
        while health[-1]["rejected"] < n_bad and time.monotonic() < deadline:
            time.sleep(0.05)
        assert health[-1]["rejected_codec"] == n_codec  # the rest the robot's safety rejected

        traj = np.array(ee)
        margin = 0.01  # tracking error around the clamped reference
        figures.record("ee_outside_workspace_max", float(
            np.max(np.maximum(lo - traj, traj - hi).clip(min=0.0))) * 1e3, "mm", "<= 10")
        assert np.all(traj >= lo - margin) and np.all(traj <= hi + margin)
        circle = start.ee_position + np.array([0.1, 0.0, 0.0])
        assert np.linalg.norm(traj[-1] - circle) < 0.06 + 0.01  # it followed the valid stream
        assert sim.stop() == 0
