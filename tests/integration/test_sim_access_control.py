"""configs/zenoh-robot-host.json5 on a real sim: who may drive, who may only watch.

Sessions are told apart by username (usrpwd): on one host every process is on `lo`, so
interface rules would prove nothing. The sim runs the shipped file, with only its listen
endpoint and the path of its credential file replaced.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.codec import decode_state, encode_state, encode_target
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session

REPO = Path(__file__).resolve().parents[2]
KEYS = Keys()
USERS = {"daemon": "daemon-secret", "viewer": "viewer-secret"}


def _robot_host_config(tmp_path: Path, mode: int = 0o600) -> Path:
    users = tmp_path / "zenoh-users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    users.chmod(mode)
    text = (REPO / "configs" / "zenoh-robot-host.json5").read_text()
    text = text.replace("/etc/lfd-daemon/zenoh-users.txt", str(users))
    cfg = tmp_path / "zenoh-robot-host.json5"
    cfg.write_text(text)
    toml = tmp_path / "robot.toml"
    toml.write_text(f'[zenoh]\nconfig_file = "{cfg}"\n')
    return toml


def _client(endpoint: str, user: str, password: str) -> zenoh.Session:
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("connect/timeout_ms", "-1")
    c.insert_json5("connect/exit_on_failure", "false")
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
    c.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return open_session(c)


def _pose(seq: int, pos: np.ndarray) -> Target:
    return Target(seq=seq, t_sent=time.monotonic(), kind=TargetKind.POSE, position=pos,
                  quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]), velocity=np.zeros(3),
                  gripper_width=math.nan)


class _Watcher:
    """Counts the states a session receives."""

    def __init__(self, session: zenoh.Session) -> None:
        self.states: list = []
        self.got = threading.Event()
        session.declare_subscriber(KEYS.state, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        self.states.append(decode_state(sample.payload.to_bytes()))
        self.got.set()


@pytest.mark.timeout(90)
def test_daemon_drives_viewer_only_watches_strangers_get_nothing(tmp_path) -> None:
    ep = free_tcp_endpoint()
    with SimProcess(listen=ep, config=_robot_host_config(tmp_path)), \
            _client(ep, "daemon", USERS["daemon"]) as daemon, \
            _client(ep, "viewer", USERS["viewer"]) as viewer, \
            _client(ep, "viewer", "wrong") as stranger:
        assert wait_alive(daemon, KEYS, "sim", timeout_s=10.0)
        link = RobotLink(daemon, KEYS)
        start, _ = link.wait_for(lambda s: True, timeout_s=5.0)
        watch, strange = _Watcher(viewer), _Watcher(stranger)
        assert watch.got.wait(5.0)  # the viewer sees states

        # the viewer's targets and forged states never arrive
        viewer_pub = viewer.declare_publisher(KEYS.target)
        fake = encode_state(start)
        for i in range(20):
            viewer_pub.put(encode_target(_pose(1000 + i, start.ee_position + [0.05, 0, 0])))
            viewer.put(KEYS.state, fake)
            time.sleep(0.01)
        forged = []
        daemon.declare_subscriber(KEYS.state, lambda s: forged.append(s.payload.to_bytes()))
        time.sleep(0.3)
        s, _ = link.wait_for(lambda s: True, timeout_s=2.0)
        assert (s.accepted, s.rejected, s.last_seq) == (0, 0, 0)
        assert fake not in forged

        # the daemon's are obeyed
        link.send(_pose(1, start.ee_position + [0.02, 0.0, 0.0]))
        s, _ = link.wait_for(lambda s: s.last_seq == 1, timeout_s=2.0)
        assert s.accepted == 1

        # a wrong password gets no session with the sim: no states, no liveliness
        assert not strange.got.is_set() and not strange.states
        assert not wait_alive(stranger, KEYS, "sim", timeout_s=1.0)
        link.close()


@pytest.mark.timeout(60)
def test_a_credential_file_others_can_read_is_refused(tmp_path) -> None:
    toml = _robot_host_config(tmp_path, mode=0o644)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    r = subprocess.run([sys.executable, "-m", "lfd_daemon", "sim", "--config", str(toml),
                        "--listen", free_tcp_endpoint()],
                       capture_output=True, text=True, timeout=30, env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "accessible by group or others" in lines[0]
    assert "chmod 600" in lines[0]


def _call(session: zenoh.Session, verb: str) -> list[dict]:
    """The JSON replies to a command (none when access control drops the query)."""
    return [json.loads(r.ok.payload.to_bytes()) for r in
            session.get(KEYS.cmd(verb), payload="{}", timeout=1.0) if r.ok is not None]


@pytest.mark.timeout(90)
def test_a_viewer_may_stop_the_arm_but_not_release_or_reset_it(tmp_path) -> None:
    """Anyone who watches the arm may disarm it; arming it again, and every other command,
    stays the operator's (the daemon user)."""
    ep = free_tcp_endpoint()
    with SimProcess(listen=ep, config=_robot_host_config(tmp_path)), \
            _client(ep, "daemon", USERS["daemon"]) as daemon, \
            _client(ep, "viewer", USERS["viewer"]) as viewer:
        assert wait_alive(daemon, KEYS, "sim", timeout_s=10.0)
        link = RobotLink(daemon, KEYS)
        link.wait_for(lambda s: True, timeout_s=5.0)
        assert [r["armed"] for r in _call(viewer, "disarm")] == [False]
        s, _ = link.wait_for(lambda s: s.disarmed, timeout_s=2.0)
        for verb in ("arm", "reset", "hold"):
            assert _call(viewer, verb) == [], verb
        time.sleep(0.2)
        s, _ = link.wait_for(lambda s: True, timeout_s=2.0)
        assert s.disarmed  # the viewer's arm never arrived
        assert [r["armed"] for r in _call(daemon, "arm")] == [True]
        link.wait_for(lambda s: not s.disarmed, timeout_s=2.0)
        link.close()
