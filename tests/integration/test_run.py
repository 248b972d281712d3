"""`lfd-daemon run` as a real process: the demo recording played in real time (about 6.5 s),
real MediaPipe, pocketsphinx on the recording's audio, Zenoh between real processes."""

from __future__ import annotations

import json
import queue
import signal
import socket
import time

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import wait_alive
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import DEMO, T_TELEOP, Daemon, check_files, entities, teleop, write_config


def test_learn_streams_a_session_and_serves_skills(tmp_path, figures):
    ep = free_tcp_endpoint()
    cfg = write_config(tmp_path, ep)
    keys = Keys()
    events: queue.Queue[tuple[str, dict]] = queue.Queue()
    with open_session(session_config(load_config(cfg).zenoh, "sim", listen=[ep])) as z:
        sub = z.declare_subscriber(
            f"{keys.prefix}/events/*",
            lambda s: events.put((str(s.key_expr).rsplit("/", 1)[1],
                                  json.loads(s.payload.to_bytes()))))
        health: list[dict] = []
        hsub = z.declare_subscriber(keys.health("daemon"),
                                    lambda s: health.append(json.loads(s.payload.to_bytes())))
        d = Daemon(tmp_path, cfg, "--source", str(DEMO), "--mode", "learn")
        out = d.session()
        assert out.parent == tmp_path / "runs"
        assert wait_alive(z, keys, "daemon", 5.0)  # the liveliness token
        got: list[tuple[str, dict]] = []
        learned: set[str] = set()
        while learned != {"reach", "move", "position"}:  # then ask the queryable, still live
            kind, rec = events.get(timeout=30.0)
            got.append((kind, rec))
            if kind == "skill":
                learned.add(rec["name"])
        replies = list(z.get(f"{keys.prefix}/skills/*", timeout=5.0))
        served = {str(r.ok.key_expr).rsplit("/", 1)[1]: json.loads(r.ok.payload.to_bytes())
                  for r in replies if r.ok is not None}
        rc, err = d.wait()
        sub.undeclare()
        hsub.undeclare()
    assert len(health) >= 3  # about 1 Hz over the 6.5 s
    assert health[-1]["node"] == "daemon" and health[-1]["session"] == str(out)
    assert 0 < health[-1]["frames"] <= 97 and health[-1]["mode"] == "learn"
    while not events.empty():
        got.append(events.get())
    assert rc == 0, err
    traj, summary = check_files(out)
    assert summary["ended_by"] == "end of source"
    labels = [s["label"] for s in json.loads((out / "segments.json").read_text())]
    assert labels == ["reach", "grasp", "move", "position", "release"]
    skills = json.loads((out / "skills.json").read_text())["skills"]
    for name in ("reach", "move", "position"):
        assert skills[name]["count"] == 1
        assert served[name]["weights"] == skills[name]["weights"]  # the file's JSON, served
    assert {"/world/camera/image/color", "/world/camera/hand/tip/filtered", "/voice/words",
            "/segments/release", "/world/skills/move/rollouts", "/health/frames_dropped"
            } <= entities(out / "run.rrd")
    words = [r["word"] for k, r in got if k == "voice"]
    assert words == ["grasp", "release"]
    acks = [ln for ln in err.splitlines() if ln.startswith("lfd-daemon: ") and "(voice)" in ln]
    assert [ln.split()[1] for ln in acks] == words  # each heard event acknowledged
    assert [r["label"] for k, r in got if k == "segment"] == labels
    fps = summary["frames"] / summary["wall_s"]
    figures.record("run_learn_frames", summary["frames"], "frames", "97 in the recording")
    figures.record("run_learn_drops", summary["drops"], "frames")
    figures.record("run_learn_fps", fps, "fps", "15 (real time)")
    figures.record("run_learn_frame_age_p50", summary["latency"]["frame_age"]["p50_ms"], "ms")
    assert summary["frames"] + summary["drops"] == 97
    assert summary["drops"] <= 5
    assert 11.0 < fps < 16.0  # paced to the recording's 15 fps, not as fast as possible


def test_sigterm_mid_run_leaves_flushed_files(tmp_path, figures):
    cfg = write_config(tmp_path, free_tcp_endpoint())
    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    d = Daemon(tmp_path, cfg, "--source", str(DEMO), "--mode", "learn",
               "--rerun", f"serve:{port}")
    out = d.session()
    time.sleep(3.5)  # after "grasp" (2.5 s), before "release" (5.3 s)
    with socket.create_connection(("127.0.0.1", port), timeout=2.0):
        pass  # the opt-in live viewer port is up
    rows_before = len((out / "trajectory.csv").read_text().splitlines()) - 1
    assert rows_before > 20  # streamed, not written at the end
    t_sig = time.monotonic()
    d.proc.send_signal(signal.SIGTERM)
    rc, err = d.wait(30.0)
    figures.record("run_sigterm_exit", time.monotonic() - t_sig, "s")
    assert rc == 0, err
    assert "Traceback" not in err
    assert "without authentication" not in err  # serve is on loopback: no warning
    with pytest.raises(ConnectionRefusedError):  # and its server went with the daemon
        socket.create_connection(("127.0.0.1", port), timeout=2.0).close()
    traj, summary = check_files(out)
    assert summary["ended_by"] == "signal"
    assert "/world/camera/image/color" in entities(out / "run.rrd")  # a complete recording
    assert rows_before <= traj.shape[0] < 97
    segs = json.loads((out / "segments.json").read_text())
    assert [s["label"] for s in segs][:2] == ["reach", "grasp"]


def test_teleop_drives_the_sim_along_the_hand(tmp_path, figures):
    r = teleop(tmp_path, DEMO)
    cfg, traj, summary, states, out = r.cfg, r.traj, r.summary, r.states, r.out
    # latency from the messages' stamps: target − capture, echoing state − target / capture
    lat = summary["latency"]
    for stage in ("capture_to_target", "target_to_arm", "capture_to_arm"):
        figures.record(f"run_teleop_{stage}_p50", lat[stage]["p50_ms"], "ms")
    assert 0 < lat["capture_to_target"]["p50_ms"] <= lat["capture_to_target"]["p99_ms"]
    assert 0 < lat["target_to_arm"]["p50_ms"] <= lat["capture_to_arm"]["p50_ms"]
    tele = summary["teleop"]
    valid = traj[:, 7] == 1
    assert tele["targets_sent"] == int(valid.sum()) > 80
    assert tele["robot_rejected"] == 0
    seqs = np.array([s.last_seq for s in states])
    assert seqs.max() == tele["targets_sent"] + 1  # the last target, then the hold at the end
    assert np.all(np.diff(seqs) >= 0)
    # target k is the k-th valid row, mapped into W
    T = np.asarray(T_TELEOP)
    mapped = traj[valid, 1:4] @ T[:3, :3].T + T[:3, 3]
    lo, hi = np.asarray(cfg.robot.workspace_min_m), np.asarray(cfg.robot.workspace_max_m)
    assert np.all((mapped >= lo) & (mapped <= hi))
    # after the first second (the arm travels from home to the hand), EE follows the path
    # (up to the hold, which is no point of the path)
    err_m = np.array([np.linalg.norm(s.ee_position - mapped[s.last_seq - 1])
                      for s in states if 15 < s.last_seq <= tele["targets_sent"]])
    figures.record("run_teleop_ee_error_median", float(np.median(err_m)) * 1e3, "mm", "< 20")
    figures.record("run_teleop_ee_error_p95", float(np.percentile(err_m, 95)) * 1e3, "mm",
                   "< 60")
    figures.record("run_teleop_targets", tele["targets_sent"], "targets")
    assert np.median(err_m) < 0.02
    assert np.percentile(err_m, 95) < 0.06
    assert {"/world/robot/target", "/world/robot/ee"} <= entities(out / "run.rrd")
    # the gripper closes after "grasp" (2.5 s) and opens again after "release" (5.3 s)
    width = np.array([s.gripper_width for s in states])
    open_m = cfg.robot.gripper_max_width_m
    assert width[0] > open_m - 0.005
    assert width.min() < 0.01
    assert width[-1] > open_m - 0.01


@pytest.mark.parametrize("argv, fragment", [
    (["--source", "/nonexistent/recording.db3"], "no such file"),
    (["--source", "bogus:thing"], "unknown source"),
    (["--source", str(DEMO), "--voice", "mic"], "live camera"),
    (["--source", str(DEMO), "--rerun", "serve:http"], "port"),
    (["--source", str(DEMO), "--max-depth", "-1"], "max-depth"),
    (["--source", str(DEMO), "--robot", "a/b"], "robot name"),
    (["--source", str(DEMO), "--mode", "dance"], "invalid choice"),
    (["--source", str(DEMO), "--mode", "teleop", "--task", "pick"], "needs --mode learn"),
    (["--source", str(DEMO), "--motion", "a/b"], "motion name"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, argv, fragment):
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    assert main(["run", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lfd-daemon: error: ") and "\n" not in err and fragment in err
    assert not (tmp_path / "runs").exists()  # no empty session left behind
