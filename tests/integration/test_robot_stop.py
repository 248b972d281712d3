"""The operator's stop: `lfd-daemon robot disarm` from another terminal, against a real sim
process that a stream of targets is driving. Disarmed, the arm stops within its braking
distance and stays put while the targets keep coming (each dropped and counted), `execute`
refuses it, and `robot arm` lets the stream drive it again."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
import time

import numpy as np

from lfd_daemon.config import load_config
from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import DEMO, T_TELEOP, Daemon, sim_and_link, write_config
from .rrd_read import values

SPEED_MPS = 0.25
LAG_MM = 5.0  # the TCP behind its reference at this speed (tracking error a few mm)


def _cli(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lfd_daemon", *argv], capture_output=True,
                          text=True, timeout=timeout)


def _sweep(link: RobotLink, cfg, stop: threading.Event,
           pause: threading.Event | None = None) -> None:
    """Targets at 50 Hz sweeping y across the workspace at SPEED_MPS, back and forth; none
    while `pause` is set."""
    lo, hi = np.asarray(cfg.robot.workspace_min_m), np.asarray(cfg.robot.workspace_max_m)
    centre, half = (lo + hi) / 2, 0.8 * (hi[1] - lo[1]) / 2
    quat = np.asarray(cfg.robot.gripper_down_quat_wxyz, dtype=float)
    t0, seq = time.monotonic(), 0
    while not stop.is_set():
        seq += 1
        d = ((time.monotonic() - t0) * SPEED_MPS) % (4 * half)  # a triangle wave, slope ±v
        y, v = (d - half, SPEED_MPS) if d < 2 * half else (3 * half - d, -SPEED_MPS)
        if pause is None or not pause.is_set():
            link.send(Target(seq, time.monotonic(), TargetKind.POSE, centre + [0.0, y, 0.0],
                             quat, np.array([0.0, v, 0.0]), float("nan")))
        time.sleep(0.02)


def test_disarm_stops_the_arm_under_a_live_stream_and_arm_gives_it_back(tmp_path, skills,
                                                                        figures, caplog):
    """... and `robot arm` restarts no motion by itself: the stream that kept coming through
    the stop drives the arm again only after it pauses."""
    states: list = []
    stop, pause = threading.Event(), threading.Event()
    with sim_and_link(tmp_path, on_state=lambda s, t: states.append((t, s))) as (
            cfg_path, cfg, _, link):
        sender = threading.Thread(target=_sweep, args=(link, cfg, stop, pause))
        sender.start()
        try:
            link.wait_for(lambda s: s.stream == link.stream_id and np.linalg.norm(s.dq) > 0.1,
                          15.0)  # moving
            time.sleep(1.0)
            t_cmd = time.monotonic()
            r = _cli("robot", "disarm", "--config", str(cfg_path))
            assert r.returncode == 0, r.stderr
            assert "disarmed; it holds its pose" in r.stdout
            time.sleep(1.5)
            st = _cli("robot", "status", "--config", str(cfg_path))
            assert st.returncode == 0 and "disarmed" in st.stdout, st
            ex = _cli("execute", str(skills), "--pick", "0.5,-0.1,0.02",
                      "--place", "0.45,0.15,0.02", "--out", str(tmp_path / "ex"), "--config",
                      str(cfg_path))
            r2 = _cli("robot", "arm", "--config", str(cfg_path))
            assert r2.returncode == 0 and "armed; it follows" in r2.stdout, r2
            armed, _ = link.wait_for(lambda s: not s.disarmed, 5.0)
            time.sleep(1.0)  # the sweep goes on: the release alone must not move the arm
            st2 = _cli("robot", "status", "--config", str(cfg_path))
            assert "armed (waiting for the targets to pause)" in st2.stdout, st2
            still, _ = link.wait_for(lambda s: True, 2.0)
            pause.set()
            time.sleep(0.1 + cfg.robot.deadman_s)
            pause.clear()
            link.wait_for(lambda s: np.linalg.norm(s.dq) > 0.1, 10.0)
            time.sleep(1.1)  # the sim's next health
            assert "robot panda: armed, t" in _cli("robot", "status", "--config",
                                                   str(cfg_path)).stdout
        finally:
            stop.set()
            sender.join()
    t = np.array([ts for ts, _ in states])
    disarmed = np.array([s.disarmed for _, s in states])
    first = int(np.argmax(disarmed))
    t_stop = t[first]
    ee = np.array([s.ee_position for _, s in states])
    # the TCP comes to rest within its braking distance and stays there while disarmed
    span = disarmed & (t > t_stop + 0.5)
    last = np.flatnonzero(disarmed)[-1]
    travel_mm = 1e3 * np.linalg.norm(ee[first:last + 1] - ee[first], axis=1).max()
    drift_mm = 1e3 * np.linalg.norm(ee[span] - ee[span][0], axis=1).max()
    # the braking distance at the braking limit, and the TCP's lag behind its reference
    limit_mm = 1e3 * SPEED_MPS**2 / (2 * cfg.robot.brake_accel_fraction
                                     * cfg.robot.max_accel_mps2) + LAG_MM
    figures.record("disarm: TCP travel after the command", travel_mm, "mm",
                   f"<= {limit_mm:.1f}")
    figures.record("disarm: TCP drift while disarmed", drift_mm, "mm", "<= 1")
    figures.record("disarm: command to disarmed state", 1e3 * (t_stop - t_cmd), "ms", "< 2000")
    assert travel_mm <= limit_mm and drift_mm <= 1.0
    assert states[last][1].dropped - states[first][1].dropped >= 50  # the stream, counted
    assert states[last][1].accepted == states[first][1].accepted
    held_mm = 1e3 * np.linalg.norm(still.ee_position - armed.ee_position)
    figures.record("arm: TCP travel while the stream had not paused", held_mm, "mm", "<= 1")
    assert held_mm <= 1.0 and still.accepted == armed.accepted
    assert still.dropped - armed.dropped >= 40  # the stream's targets, dropped, counted
    assert ex.returncode == 69, ex.stderr  # execute is refused before it resets the arm
    assert "is disarmed" in ex.stderr and ex.stderr.count("\n") == 1
    assert not (tmp_path / "ex").exists()
    said = [r.getMessage() for r in caplog.records if r.name == "lfd_daemon.transport.link"]
    assert any("disarmed: it drops every target" in m for m in said), said  # a daemon says it
    assert any("armed: it takes targets again" in m for m in said), said


def test_a_reset_during_the_wait_after_arm_ends_no_wait(tmp_path):
    """Armed again under a live stream, then reset (its clock and counts back to 0): the sim
    still waits for the stream to pause, and the sender's link still says so; after the
    pause the stream drives the arm and the link says it no longer waits."""
    stop, pause = threading.Event(), threading.Event()
    with sim_and_link(tmp_path) as (_, cfg, _, link):
        sender = threading.Thread(target=_sweep, args=(link, cfg, stop, pause))
        sender.start()
        try:
            link.wait_for(lambda s: s.accepted > 20, 15.0)
            assert link.command("disarm", {})["armed"] is False
            link.wait_for(lambda s: s.disarmed and s.dropped >= 5, 2.0)  # through the stop
            assert link.command("arm", {})["armed"] is True
            link.wait_for(lambda s: not s.disarmed, 2.0)
            assert link.waiting_for_pause
            reset = link.command("reset", {})
            # after the reset (its numbering back to 0), 0.3 s of the stream
            after, _ = link.wait_for(lambda s: s.last_seq == 0 and s.t > 0.3, 5.0)
            assert after.accepted == 0 and after.dropped > 10  # dropped: still waiting
            assert np.linalg.norm(after.ee_position - np.asarray(reset["ee_position"])) < 1e-3
            assert link.waiting_for_pause
            pause.set()
            time.sleep(0.1 + cfg.robot.deadman_s)
            pause.clear()
            link.wait_for(lambda s: s.accepted > 0, 5.0)
            assert not link.waiting_for_pause
        finally:
            stop.set()
            sender.join()


def test_disarm_without_a_sim_is_one_line_and_exit_69(tmp_path):
    cfg_path = write_config(tmp_path, free_tcp_endpoint())
    for verb in ("disarm", "status"):
        r = _cli("robot", verb, "--config", str(cfg_path))
        assert r.returncode == 69, r.stderr
        assert r.stderr.count("\n") == 1 and "is the sim running?" in r.stderr, r.stderr


@contextlib.contextmanager
def _teleop_on_a_disarmed_robot(tmp_path):
    """A sim, disarmed, and `run --mode teleop` on the demo started against it: (link, the
    state at the disarm, the daemon)."""
    with sim_and_link(tmp_path, T_TELEOP) as (cfg_path, _, _, link):
        link.wait_for(lambda _s: True, 10.0)
        assert link.command("disarm", {})["armed"] is False
        home, _ = link.latest()
        yield link, home, Daemon(tmp_path, cfg_path, "--source", str(DEMO), "--mode", "teleop")


def test_a_daemon_on_a_disarmed_robot_shows_it_in_its_status_panel(tmp_path):
    """`run --mode teleop` on the demo against a disarmed sim: its targets are all dropped,
    and the viewer's status panel says why, not only "armed no"."""
    with _teleop_on_a_disarmed_robot(tmp_path) as (link, home, d):
        out = d.session()
        rc, err = d.wait()
        end, _ = link.latest()
    assert rc == 0, err
    sent = json.loads((out / "summary.json").read_text())["teleop"]["targets_sent"]
    assert end.disarmed and end.accepted == 0 and end.dropped >= sent > 90  # each one dropped
    assert np.linalg.norm(end.ee_position - home.ee_position) < 1e-3
    _, text = values(out / "run.rrd", "/status", "Text")
    assert any("disarmed: it drops every target" in x and "armed no" in x for x in text)


def test_a_daemon_streaming_through_a_release_waits_and_its_panel_says_so(tmp_path):
    """`robot arm` while a teleop daemon streams the demo into a disarmed sim: the arm stays
    put while the daemon's targets keep coming, and the status panel says why it does not
    follow (armed yes, following no, and what releases it)."""
    with _teleop_on_a_disarmed_robot(tmp_path) as (link, home, d):
        link.wait_for(lambda s: s.dropped >= 10, 30.0)  # the daemon streams, all dropped
        assert link.command("arm", {})["armed"] is True
        armed, _ = link.wait_for(lambda s: not s.disarmed, 2.0)
        time.sleep(0.5)
        held, _ = link.latest()
        out = d.session()
        rc, err = d.wait()
    assert rc == 0, err
    assert held.dropped - armed.dropped >= 3  # the daemon's targets kept coming: dropped
    assert held.accepted == armed.accepted == 0
    assert np.linalg.norm(held.ee_position - home.ee_position) < 1e-3
    _, text = values(out / "run.rrd", "/status", "Text")
    waiting = [x for x in text if "armed again: it takes our targets once they pause" in x]
    assert waiting and all("armed **yes**" in x and "following no" in x for x in waiting), text


STOP_CONFIG = """
[voice.keywords.en]
grasp = ["grasp"]
release = ["release"]
stop = ["stop"]
"""
T_STOP = 3.4  # between the demo's grasp (2.0 s) and release (4.8 s): the arm is moving


def test_a_spoken_stop_disarms_the_robot_of_a_teleop_session(tmp_path, figures):
    """The person teaching says "stop" (an opt-in keyword): the daemon disarms the robot, so
    it stops within its braking distance however the hand goes on; the segmenter never sees
    the word, and the cycle's grasp and release still cut the demonstration."""
    rows = (DEMO / "transcript.csv").read_text().splitlines()
    transcript = tmp_path / "transcript.csv"
    words = sorted([*rows[1:], f"{T_STOP},stop"], key=lambda r: float(r.split(",")[0]))
    transcript.write_text("\n".join([rows[0], *words]) + "\n")
    states: list = []
    with sim_and_link(tmp_path, T_TELEOP, STOP_CONFIG,
                      lambda s, t: states.append(s)) as (cfg_path, cfg, _, link):
        link.wait_for(lambda _s: True, 10.0)
        d = Daemon(tmp_path, cfg_path, "--source", str(DEMO), "--voice", str(transcript),
                   "--mode", "both")
        out = d.session()
        rc, err = d.wait()
        time.sleep(0.3)
    assert rc == 0, err
    assert "lfd-daemon: stop at t=3.40 s (voice)" in err, err[-2000:]
    assert f"stop at t={T_STOP:.2f} s: robot panda disarmed" in err, err[-2000:]
    first = next(i for i, s in enumerate(states) if s.disarmed)
    end = states[-1]
    assert end.disarmed and end.accepted == states[first].accepted, (states[first], end)
    ee = np.array([s.ee_position for s in states[first:]])
    travel_mm = 1e3 * np.linalg.norm(ee - ee[0], axis=1).max()
    dropped = end.dropped - states[first].dropped
    # the braking distance from the TCP's speed when it was disarmed (over the 20 ms before)
    k = next(i for i in range(first, -1, -1) if states[first].t - states[i].t >= 0.02)
    v = np.linalg.norm(states[first].ee_position - states[k].ee_position) \
        / (states[first].t - states[k].t)
    limit_mm = 1e3 * v**2 / (2 * cfg.robot.brake_accel_fraction
                             * cfg.robot.max_accel_mps2) + LAG_MM
    figures.record("spoken stop: TCP travel after disarm", travel_mm, "mm",
                   f"<= {limit_mm:.1f} (at {v:.2f} m/s)")
    figures.record("spoken stop: targets dropped after it", dropped, "", "> 30")
    assert travel_mm <= limit_mm, (travel_mm, v)  # braked, then held
    assert dropped > 30, (dropped, err[-2000:])  # the hand's targets after it
    labels = [s["label"] for s in json.loads((out / "segments.json").read_text())]
    assert labels == ["reach", "grasp", "move", "position", "release"], labels


class _ServiceSim:
    """`lfd-daemon sim` started as a service starts it: by nobody's command (no parent to die
    with), so its stop is kept across restarts."""

    def __init__(self, cfg_path) -> None:
        self.argv = [sys.executable, "-m", "lfd_daemon", "sim", "--config", str(cfg_path)]

    def __enter__(self) -> _ServiceSim:
        self.proc = subprocess.Popen(self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        line = self.proc.stdout.readline()
        assert line.startswith("lfd-daemon sim: ready"), (line, self.proc.stderr.read())
        return self

    def __exit__(self, *_exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()  # as a crash would: nothing is written on the way out
        self.proc.wait(10)
        self.stderr = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()


def _status(cfg_path) -> str:
    r = _cli("robot", "status", "--config", str(cfg_path))
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_a_disarm_outlives_a_crashed_sim_until_arm(tmp_path):
    """A robot's user stop stays engaged until it is released: a sim killed and restarted
    (systemd's Restart=on-failure) after `robot disarm` starts disarmed, says why, and drops
    targets; `robot arm` releases it for good."""
    ep = free_tcp_endpoint()
    data = tmp_path / "data"
    cfg_path = write_config(tmp_path, ep, extra=f'[paths]\ndata_dir = "{data}"\n')
    latch = data / "panda.disarmed"
    with _ServiceSim(cfg_path) as sim:
        assert ": armed," in _status(cfg_path)
        assert _cli("robot", "disarm", "--config", str(cfg_path)).returncode == 0
        assert latch.is_file()
    with _ServiceSim(cfg_path) as sim, \
            open_session(session_config(load_config(cfg_path).zenoh, "node")) as z, \
            RobotLink(z, Keys()) as link:
        s0, _ = link.wait_for(lambda s: True, 5.0)
        assert s0.disarmed
        quat = np.array([0.0, 1.0, 0.0, 0.0])
        for seq in range(1, 11):
            link.send(Target(seq, time.monotonic(), TargetKind.POSE,
                             s0.ee_position + [0.05, 0.0, 0.0], quat, np.zeros(3), float("nan")))
            time.sleep(0.02)
        s, _ = link.wait_for(lambda s: s.dropped >= 10, 5.0)
        assert s.disarmed and s.accepted == 0
        assert np.linalg.norm(s.ee_position - s0.ee_position) < 1e-3
        assert _cli("robot", "arm", "--config", str(cfg_path)).returncode == 0
        assert not latch.exists()
    lines = [ln for ln in sim.stderr.splitlines() if "starts disarmed" in ln]
    assert len(lines) == 1 and str(latch) in lines[0] and "robot arm" in lines[0], sim.stderr
    with _ServiceSim(cfg_path) as sim:
        assert ": armed," in _status(cfg_path)
    assert "starts disarmed" not in sim.stderr


def test_a_sim_a_command_started_keeps_no_stop(tmp_path):
    """A sim that `run`, `execute` or `demo` started for itself dies with it, and so does its
    stop: no latch is written for it."""
    ep = free_tcp_endpoint()
    data = tmp_path / "data"
    cfg_path = write_config(tmp_path, ep, extra=f'[paths]\ndata_dir = "{data}"\n')
    with SimProcess(listen=ep, config=cfg_path):
        assert _cli("robot", "disarm", "--config", str(cfg_path)).returncode == 0
        assert "disarmed" in _status(cfg_path)
    assert not (data / "panda.disarmed").exists()


def test_a_stop_that_cannot_be_kept_still_stops_and_says_so(tmp_path):
    """The latch's directory cannot be made (a file is in the way): the disarm holds now and
    the journal says a restart would lose it."""
    ep = free_tcp_endpoint()
    (tmp_path / "data").write_text("not a directory")
    cfg_path = write_config(tmp_path, ep, extra=f'[paths]\ndata_dir = "{tmp_path / "data"}"\n')
    with _ServiceSim(cfg_path) as sim:
        r = _cli("robot", "disarm", "--config", str(cfg_path))
        assert r.returncode == 0 and "disarmed" in r.stdout, r.stderr
        assert ": disarmed," in _status(cfg_path)
    lines = [ln for ln in sim.stderr.splitlines() if "latch" in ln]
    assert len(lines) == 1 and "disarmed now, but a restarted sim starts armed" in lines[0], \
        sim.stderr
