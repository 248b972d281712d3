"""Losing the sim is visible (issue 12.4): kill -9 the sim under `run --mode both`, restart it;
the daemon logs the loss and the recovery with the gap, health shows the link down and the
last gap, the summary counts the loss and the time without states. Real processes, Zenoh on
loopback."""

from __future__ import annotations

import json
import re
import signal
import time

import cv2
import numpy as np

from lfd_daemon.config import load_config
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import Daemon

BACK = re.compile(r"robot link back: ([0-9.]+) s without states")


def _images(root, n):
    """A 20 s recording at 15 fps with no hand: the sim's states flow all the same."""
    (root / "rgb").mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(root / "rgb" / f"{i:04d}.png"), np.full((120, 160, 3), i % 200, np.uint8))
    return root


def _wait_line(d: Daemon, pattern: str, timeout_s: float) -> tuple[float, str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in list(d.stderr):
            if pattern in line:
                return time.monotonic(), line
        assert d.proc.poll() is None, "".join(d.stderr)
        time.sleep(0.02)
    raise AssertionError(f"no {pattern!r} line; stderr:\n" + "".join(d.stderr[-30:]))


def test_sim_killed_and_restarted_is_reported_with_its_gap(tmp_path, figures):
    ep, ep_test = free_tcp_endpoint(), free_tcp_endpoint()
    cfg_path = tmp_path / "cfg.toml"
    cfg_path.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}", "{ep_test}"]\n'
                        "[camera]\nfps = 15.0\n")
    src = _images(tmp_path / "imgs", 300)
    keys = Keys()
    health: list[dict] = []
    with open_session(session_config(load_config(cfg_path).zenoh, "sim",
                                     listen=[ep_test])) as z:
        hsub = z.declare_subscriber(keys.health("daemon"),
                                    lambda s: health.append(json.loads(s.payload.to_bytes())))
        sim = SimProcess(listen=ep, config=cfg_path)
        sim.start()
        try:
            d = Daemon(tmp_path, cfg_path, "--source", f"images:{src}", "--voice", "none",
                       "--mode", "both")
            out = d.session()
            time.sleep(1.5)
            assert "robot link" not in "".join(d.stderr)
            assert sim.proc is not None
            sim.proc.kill()  # SIGKILL: no goodbye on Zenoh
            t_kill = time.monotonic()
            sim.proc.wait(5.0)
            t_lost, _ = _wait_line(d, "robot link lost", 5.0)
            time.sleep(max(0.0, t_kill + 2.0 - time.monotonic()))
            sim = SimProcess(listen=ep, config=cfg_path)
            sim.start()
            t_ready = time.monotonic()
            t_back, line = _wait_line(d, "robot link back", 15.0)
            time.sleep(1.2)  # a health message after the recovery
            d.proc.send_signal(signal.SIGTERM)
            rc, err = d.wait(30.0)
        finally:
            sim.stop()
        hsub.undeclare()
    assert rc == 0, err
    assert "Traceback" not in err
    gap_logged = float(BACK.search(line).group(1))
    link = json.loads((out / "summary.json").read_text())["teleop"]["robot_link"]
    figures.record("robot_link_lost_detected", t_lost - t_kill, "s", "0.5 + 0.1 poll")
    figures.record("robot_link_gap", link["last_gap_s"], "s")
    figures.record("robot_link_gap_window", t_back - t_kill, "s", "kill → back line seen")
    assert 0.45 < t_lost - t_kill < 1.5
    assert link["lost"] == 1 and link["up"] is True
    assert abs(link["last_gap_s"] - gap_logged) < 0.01
    # the gap lies between the restarted sim being ready and the back line being read
    assert t_ready - t_kill - 0.1 < link["last_gap_s"] < t_back - t_kill + 0.2  # states jitter
    assert link["without_states_s"] == link["last_gap_s"]
    table = [r for r in "".join(d.stdout).splitlines() if r.startswith("teleop")]
    assert len(table) == 1 and "link lost 1 time(s)" in table[0], table  # in the figures too
    robots = [h["robot"]["robot_link"] for h in health if h.get("robot")]
    assert any(not r["up"] and r["lost"] == 1 for r in robots)  # down, while it lasted
    assert robots[-1]["up"] and robots[-1]["last_gap_s"] == link["last_gap_s"]
