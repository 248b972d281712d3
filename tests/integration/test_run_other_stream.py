"""Two daemons on one robot: the sim follows one stream of targets (the stream ids on the
wire) and drops the other's while it lives. The daemon whose targets are dropped said
nothing; now it logs it, its status panel says it, and its summary and terminal table count
it. Real processes: a sim, `run --mode teleop` on the demo, and a second stream of targets
from this test's own Zenoh session, as another daemon would send them."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from lfd_daemon.messages import Target, TargetKind
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.session.runfiles import read_trajectory
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink

from .daemon_run import DEMO, T_TELEOP, Daemon, sim_and_link, write_config
from .rrd_read import values

FOREIGN_SEQ = 1_000_000  # another daemon that has been teaching for a while


def _send(link: RobotLink, seqs, position, quat, stop: threading.Event) -> None:
    for seq in seqs:
        if stop.is_set():
            return
        link.send(Target(seq, time.monotonic(), TargetKind.POSE, position, quat, np.zeros(3),
                         float("nan")))
        time.sleep(0.02)


def _foreign(cfg, link: RobotLink, stop: threading.Event, first: int = 1) -> threading.Thread:
    """Another daemon: targets at 50 Hz holding the workspace's centre, numbered from
    `first`, on a thread of their own (started)."""
    centre = (np.asarray(cfg.robot.workspace_min_m) + np.asarray(cfg.robot.workspace_max_m)) / 2
    quat = np.asarray(cfg.robot.gripper_down_quat_wxyz, dtype=float)
    th = threading.Thread(target=_send, args=(link, range(first, first + 100_000), centre,
                                              quat, stop), daemon=True)
    th.start()
    return th


def test_a_robot_that_follows_another_daemon_is_reported(tmp_path):
    stop = threading.Event()
    with sim_and_link(tmp_path, T_TELEOP) as (cfg_path, cfg, _, link):
        other = _foreign(cfg, link, stop, FOREIGN_SEQ + 1)  # teaching for a while already
        try:
            link.wait_for(lambda s: s.last_seq > FOREIGN_SEQ, 10.0)  # the sim follows it
            d = Daemon(tmp_path, cfg_path, "--source", str(DEMO), "--mode", "teleop")
            out = d.session()
            rc, err = d.wait()
        finally:
            stop.set()
            other.join(2.0)
    assert rc == 0, err
    assert "Traceback" not in err
    began = [ln for ln in err.splitlines() if "follows another stream of targets" in ln]
    assert len(began) == 1 and "ours are dropped" in began[0], err[-3000:]
    teleop = json.loads((out / "summary.json").read_text())["teleop"]
    link_figures = teleop["robot_link"]
    assert link_figures["other_stream"] == 1
    # a target every frame for the whole demo (6.5 s), and every one went unheeded
    span_s = float(np.ptp(read_trajectory(out / "trajectory.csv")[:, 0]))
    assert span_s - 0.5 <= link_figures["other_stream_s"] <= span_s + 1.5, (link_figures, span_s)
    assert teleop["robot_last_seq"] > FOREIGN_SEQ
    table = [r for r in "".join(d.stdout).splitlines() if r.startswith("teleop")]
    assert len(table) == 1 and "followed another stream 1 time(s)" in table[0], table
    _, text = values(out / "run.rrd", "/status", "Text")  # and the viewer's status panel
    assert any("follows another stream of targets; ours are dropped" in x for x in text)


def test_a_daemon_whose_targets_are_followed_says_nothing_of_another_stream(tmp_path):
    """The check's other side: alone on the sim, a run never reports another stream, even
    though the sim echoes the previous run's higher numbers until it adopts the new ones."""
    ep = free_tcp_endpoint()
    cfg_path = write_config(tmp_path, ep, T_TELEOP)
    with SimProcess(listen=ep, config=cfg_path):
        outs, errs = [], []
        for _ in range(2):  # the second run starts at sequence 1 again
            d = Daemon(tmp_path, cfg_path, "--source", str(DEMO), "--mode", "teleop")
            outs.append(d.session())
            rc, err = d.wait()
            assert rc == 0, err
            errs.append(err)
    for out, err in zip(outs, errs, strict=True):
        assert "another stream" not in err
        link_figures = json.loads((out / "summary.json").read_text())["teleop"]["robot_link"]
        assert link_figures["other_stream"] == 0 and link_figures["other_stream_s"] == 0.0



def test_two_daemons_whose_numbers_cross_never_take_turns_on_the_arm(tmp_path):
    """Both daemons number from 1 at about the same rate, as when they start together: the
    sim took whichever target was newer, so the arm turned to one daemon's point and then the
    other's. Now it follows the first stream while that lives, and the second once the first
    has been silent for the deadman time."""
    states = []
    with sim_and_link(tmp_path, T_TELEOP, on_state=lambda s, _t: states.append(s)) as (
            _, cfg, z, a), RobotLink(z, Keys()) as b:
        quat = np.asarray(cfg.robot.gripper_down_quat_wxyz, dtype=float)
        lo, hi = np.asarray(cfg.robot.workspace_min_m), np.asarray(cfg.robot.workspace_max_m)
        p_a, p_b = lo + (hi - lo) * [0.5, 0.3, 0.5], lo + (hi - lo) * [0.5, 0.7, 0.5]
        stop = threading.Event()
        first = threading.Thread(target=_send, args=(a, range(1, 200), p_a, quat, stop))
        first.start()
        a.wait_for(lambda s: s.stream == a.stream_id
                   and np.linalg.norm(s.ee_position - p_a) < 0.01, 15.0)
        n0 = len(states)
        n = states[-1].last_seq  # b's numbers run 3 ahead of a's for 0.5 s, then 3 behind
        second = threading.Thread(target=_send, args=(
            b, [n + i + (3 if i < 25 else -3) for i in range(150)], p_b, quat, stop))
        second.start()
        time.sleep(1.6)
        overlap = states[n0:]
        assert b.other_stream  # the second daemon knows its targets go unheeded
        stop.set()
        first.join()
        second.join()
        assert {s.stream for s in overlap} == {a.stream_id}
        ee = np.array([s.ee_position for s in overlap])
        assert np.linalg.norm(ee - p_a, axis=1).max() < 0.01  # it never left a's point
        assert overlap[-1].dropped - overlap[0].dropped >= 50  # b's targets, counted
        # a silent, b goes on: the sim takes b's stream after the deadman time
        b_only = threading.Event()
        third = threading.Thread(target=_send, args=(b, range(1, 200), p_b, quat, b_only))
        third.start()
        try:
            b.wait_for(lambda s: s.stream == b.stream_id
                       and np.linalg.norm(s.ee_position - p_b) < 0.01, 15.0)
        finally:
            b_only.set()
            third.join()


def _execute(skills, out, cfg_path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "lfd_daemon", "execute", str(skills), "--pick", "0.5,-0.1,0.02",
         "--place", "0.45,0.15,0.02", "--out", str(out), "--config", str(cfg_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_execute_refuses_a_robot_another_daemon_drives(tmp_path, skills):
    """Before, `execute` reset the arm under the other daemon, streamed a plan the sim
    dropped, and exited 0 with the object 255 mm from its place."""
    stop = threading.Event()
    with sim_and_link(tmp_path, T_TELEOP) as (cfg_path, cfg, _, link):
        th = _foreign(cfg, link, stop)
        try:
            link.wait_for(lambda s: s.stream == link.stream_id, 10.0)
            _, err = (proc := _execute(skills, tmp_path / "ex", cfg_path)).communicate(
                timeout=120)
        finally:
            stop.set()
            th.join()
    assert proc.returncode == 69, err
    assert err.strip().count("\n") == 0 and "another daemon drives it" in err, err
    assert not (tmp_path / "ex").exists()


def test_execute_stops_when_another_daemon_takes_the_robot(tmp_path, skills):
    """`execute` is stopped (SIGSTOP) for longer than the deadman time while another daemon
    sends: the sim then follows that one, and `execute` ends with one line instead of
    streaming a plan nobody follows."""
    stop, th = threading.Event(), None
    with sim_and_link(tmp_path, T_TELEOP) as (cfg_path, cfg, _, link):
        proc = _execute(skills, tmp_path / "ex", cfg_path)
        try:
            link.wait_for(lambda s: s.stream not in (0, link.stream_id) and s.accepted > 50,
                          60.0)  # execute's plan is being followed
            th = _foreign(cfg, link, stop)
            time.sleep(0.5)
            os.kill(proc.pid, signal.SIGSTOP)
            link.wait_for(lambda s: s.stream == link.stream_id, 5.0)
            os.kill(proc.pid, signal.SIGCONT)
            _, err = proc.communicate(timeout=60)
        finally:
            stop.set()
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGCONT)
            if proc.poll() is None:
                proc.kill()
            if th is not None:
                th.join()
    assert proc.returncode == 69, err
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1 and "drops ours: another daemon drives it" in lines[0], err
    assert "Traceback" not in err
    assert not (tmp_path / "ex").exists()
