"""The Rerun viewer as the operator's window (issue 13): the robot drawn from the MuJoCo
model and moved from the sim state, a layout per kind of run, the status panel, read back
from real run files with Rerun's own readers."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

from lfd_daemon.cli import main
from lfd_daemon.logging_rerun.blueprint import KINDS, blueprint_for
from lfd_daemon.logging_rerun.robot import geometry, log_geometry
from lfd_daemon.logging_rerun.status import (
    RobotStatus,
    SessionStatus,
    SkillStatus,
    StatusLog,
    status_markdown,
)
from lfd_daemon.robot.model import load_model
from lfd_daemon.robot.process import free_tcp_endpoint

from .rrd_read import assert_robot, blueprint_views, columns, frames, static_values, values

PICK, PLACE = np.array([0.5, -0.1, 0.02]), np.array([0.45, 0.15, 0.02])
TCP_IN_HAND_M = np.array([0.0, 0.0, 0.1034])  # panda.xml's tcp site
EXECUTE_VIEWS = {("3D", "robot"), ("TimeSeries", "joint torques (Nm)"),
                 ("TimeSeries", "tracking error (mm)"), ("TimeSeries", "gripper width (mm)"),
                 ("TextDocument", "status")}


def _quat_rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    x, y, z, w = q_xyzw
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def test_every_visual_geom_is_drawn_under_its_body():
    m = load_model()
    g = geometry(m)
    bodies = ["link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand",
              "left_finger", "right_finger"]
    assert set(g) == ({f"world/robot/links/{b}" for b in bodies}
                      | {"world/scene/table", "world/scene/object"})
    visual = sum(int(m.geom_group[i]) in (0, 1) for i in range(m.ngeom))
    drawn = 0
    for arch in g.values():
        for a in arch:
            for comp in ("half_sizes", "radii"):
                batch = getattr(a, comp, None)
                if batch is not None and type(a).__name__ in ("Boxes3D", "Capsules3D"):
                    drawn += len(batch.as_arrow_array())
                    break
    assert drawn == visual  # every visual geom once; the payload (group 2) is not drawn


def test_cylinders_and_meshes_become_triangle_meshes(tmp_path):
    m = mujoco.MjModel.from_xml_string("""<mujoco><asset>
      <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/></asset>
      <worldbody><body name="link0"><geom type="cylinder" size="0.05 0.1" pos="0 0 0.3"/>
      <geom type="mesh" mesh="tet"/><geom type="ellipsoid" size="0.1 0.2 0.3"/></body>
      </worldbody></mujoco>""")
    g = geometry(m)["world/robot/links/link0"]
    kinds = sorted(type(a).__name__ for a in g)
    assert kinds == ["Ellipsoids3D", "Mesh3D", "Mesh3D"]
    cyl = next(a for a in g if type(a).__name__ == "Mesh3D"
               and len(a.vertex_positions.as_arrow_array()) > 4)
    v = np.array(cyl.vertex_positions.as_arrow_array().to_pylist())
    np.testing.assert_allclose([v[:, 2].min(), v[:, 2].max()], [0.2, 0.4], atol=1e-6)
    np.testing.assert_allclose(np.hypot(v[:-2, 0], v[:-2, 1]), 0.05, atol=1e-6)
    path = tmp_path / "m.rrd"
    rec = rr.RecordingStream("t")
    rec.save(str(path))
    logged = log_geometry(rec, m)
    rec.flush()
    del rec
    assert "world/robot/links/link0/mesh3d" in logged
    assert static_values(path, "/world/robot/links/link0/mesh3d", "Position3D")


def test_status_markdown_says_what_the_session_does():
    s = SessionStatus("both", segment_open="move", last_segment="reach", last_keyword="grasp",
                      keyword_source="transcript", keyword_t=3.25,
                      skills=(SkillStatus("reach", 2, "ok"), SkillStatus("move", 1)),
                      robot=RobotStatus(armed=True, holding=False, following=True,
                                        deadman=False, gripper_width_m=0.041),
                      fps=29.6, latency_p95_ms=41.2, drops=3)
    md = status_markdown(s)
    for part in ("## both", "**segment open:** move", "**last segment:** reach",
                 "grasp (transcript) at 3.25 s", "| reach | 2 | ok |", "| move | 1 | — |",
                 "armed **yes**", "holding pose no", "following **yes**", "deadman no",
                 "gripper 41 mm", "30 fps", "latency p95 41 ms", "drops 3"):
        assert part in md, part
    # the growing skill table last: the panel cuts off the bottom, not the robot or the rates
    assert md.index("**robot:**") < md.index("drops 3") < md.index("| skill |")
    assert "robot" not in status_markdown(SessionStatus("process"))
    closed = status_markdown(SessionStatus("teleop", robot=RobotStatus(gripper_width_m=-4e-4)))
    assert "gripper 0 mm" in closed and "-0" not in closed  # fingers pressed past closed
    stopped = status_markdown(SessionStatus("teleop", robot=RobotStatus(armed=False,
                                                                        disarmed=True)))
    assert "armed no" in stopped and "disarmed: it drops every target" in stopped
    assert "disarmed" not in md


def test_status_is_logged_on_change_and_rates_at_most_once_a_second(tmp_path):
    path = tmp_path / "s.rrd"
    rec = rr.RecordingStream("t")
    rec.save(str(path))
    log = StatusLog(rec, SessionStatus("learn"))
    logged = [log.set(i / 30, fps=29.0 + (i % 3)) for i in range(90)]  # 3 s of fps jitter
    assert sum(logged) == 3 and logged[0]
    assert log.set(3.01, last_keyword="grasp", keyword_source="vosk")  # at once
    assert not log.set(3.02, last_keyword="grasp")  # unchanged
    rec.flush()
    del rec
    t, text = values(path, "/status", "Text")
    assert len(t) == 4 and "grasp (vosk)" in text[-1]


def test_a_status_set_from_another_thread_sits_at_its_frame(tmp_path):
    """Rerun's timelines are per thread: a status document set from a thread that logs no
    frames (the loop, the robot view) carried that thread's last `frame`, so the frame
    timeline showed an older state after a newer one (seen in `demo`'s run.rrd: the grasp
    keyword back after the release). Each document now sits at its frame, and never before the
    newest one: the keyword heard late shows from the newest document on, never earlier."""
    import threading

    from lfd_daemon.config import RerunConfig
    from lfd_daemon.logging_rerun.logger import RunLogger, open_recording
    from lfd_daemon.messages import Frame, HandObservation, HandState, Intrinsics

    path = tmp_path / "s.rrd"
    rec = open_recording(path, kind="learn")
    logger = RunLogger(rec, RerunConfig(), kind="learn")
    K = Intrinsics.from_fov(64, 48, 60.0)
    nan3 = np.full(3, np.nan)
    for i in range(40):  # 30 fps, logged from this thread
        t = i / 30
        frame = Frame(i, t, np.zeros((48, 64, 3), np.uint8), "rgb", None, K)
        lm = np.full((21, 3), np.nan)
        obs = HandObservation(i, t, False, np.full((21, 2), np.nan), lm, lm, 0.0, -1, "none",
                              np.full(21, np.nan))
        logger.log_frame(frame, obs, HandState(i, t, False, nan3, nan3, lm, False), nan3)
        if i == 25:  # the keyword said at frame 20, heard 5 frames later, on another thread
            th = threading.Thread(target=logger.status.set, args=(20 / 30,),
                                  kwargs={"last_keyword": "grasp", "keyword_source": "vosk"})
            th.start()
            th.join()
        if i == 22:  # meanwhile a document without the keyword yet, at frame 22
            logger.status.set(t, segment_open="move/position")
    rec.flush()
    del rec
    view = rr.dataframe.load_recording(str(path)).view(index="frame", contents="/status")
    table = view.filter_is_not_null("/status:Text").select("frame", "/status:Text").read_all()
    frames = table.column("frame").to_pylist()
    texts = [v[0] for v in table.column("/status:Text").to_pylist()]
    heard = [f for f, txt in zip(frames, texts, strict=True) if "grasp (vosk)" in txt]
    assert heard and heard[0] == 22  # the newest document when it was heard (frame 22's)
    assert all(("grasp (vosk)" in txt) == (f >= 22)
               for f, txt in zip(frames, texts, strict=True))
    assert frames == sorted(frames)


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_has_a_layout(kind):
    assert blueprint_for(kind) is not None
    with pytest.raises(ValueError, match="unknown kind"):
        blueprint_for("teleoperation")


def check_execute_rrd(rrd: Path, duration_s: float, *, in_process: bool) -> None:
    """What an execute run's file must show (shared with test_execute's Zenoh run)."""
    assert_robot(rrd, duration_s)
    t_hand, hand = values(rrd, "/world/robot/links/hand", "Translation3D")
    _, quat = values(rrd, "/world/robot/links/hand", "RotationQuat")
    t_ee, ee = values(rrd, "/world/robot/ee", "Position3D")
    np.testing.assert_array_equal(t_hand, t_ee)
    tcp = np.array([np.array(p) + _quat_rotate(np.array(q), TCP_IN_HAND_M)
                    for p, q in zip(hand, quat, strict=True)])
    # the drawn hand is where the robot reported its TCP: forward kinematics of the state;
    # in process the EE is the TCP at the control instant, one 1 ms step before the pose
    lag_m = 2e-3 if in_process else 1e-4
    assert np.abs(tcp - np.array(ee)).max() < lag_m
    assert np.linalg.norm(tcp[-1] - tcp[0]) > 0.05  # and it moved
    _, obj = values(rrd, "/world/scene/object", "Translation3D")
    assert np.linalg.norm(np.array(obj[0]) - PICK) < 0.01
    assert np.linalg.norm(np.array(obj[-1]) - PLACE) < (0.02 if in_process else 0.03)
    t_status, text = values(rrd, "/status", "Text")
    assert text[0].startswith("## execute")
    assert all(f"**phase:** {p}" in "".join(text) for p in ("reach", "move", "release"))
    assert "| reach |" in text[0]  # the skills with their demonstration counts
    assert "following **yes**" in text[0] and "deadman no" in text[0]  # the plan streams
    assert "holding pose **yes**" in text[-1] and "following no" in text[-1]  # then it settles
    views = {(c, n) for c, n, _ in blueprint_views(rrd)}
    assert views == EXECUTE_VIEWS  # the execute layout: no camera, voice or hand panels
    for name in ("reach", "move", "position"):  # the skills view: demos beside rollouts
        for part in ("demos", "rollouts"):
            assert static_values(rrd, f"/world/skills/{name}/{part}", "LineStrip3D"), name
    cols = columns(rrd)
    assert "/world/camera/image" in cols  # the camera's frustum in the same world
    assert not any(p.startswith("/world/camera/hand") for p in cols)


def test_execute_fast_file_shows_the_robot(skills, tmp_path, figures):
    out = tmp_path / "run"
    assert main(["execute", str(skills), "--pick", ",".join(map(str, PICK)), "--place",
                 ",".join(map(str, PLACE)), "--out", str(out), "--fast"]) == 0
    rrd = out / "run.rrd"
    t, _ = values(rrd, "/world/robot/q/joint1", "Scalar")
    rate = (t.size - 1) / (t[-1] - t[0])
    figures.record("execute --fast joint samples", rate, "Hz", ">= 999")
    assert rate >= 999  # every 1 kHz step
    check_execute_rrd(rrd, t[-1], in_process=True)


def test_sim_rerun_records_the_robot_at_1khz(tmp_path, figures):
    rrd = tmp_path / "sim.rrd"
    endpoint = free_tcp_endpoint()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with subprocess.Popen([sys.executable, "-m", "lfd_daemon", "sim", "--listen", endpoint,
                           "--robot", "viewer", "--rerun", str(rrd)], stdout=subprocess.PIPE,
                          text=True, env=env) as p:
        assert p.stdout is not None
        assert "ready" in p.stdout.readline()
        try:
            p.wait(2.0)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGTERM)
        assert p.wait(20) == 0
    t, _ = values(rrd, "/world/robot/q/joint1", "Scalar")
    figures.record("sim --rerun joint samples", t.size / (t[-1] - t[0]), "Hz", ">= 999")
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-9)  # every step, none missing
    assert_robot(rrd, t[-1])
    assert {c for c, _, _ in blueprint_views(rrd)} == {"3D", "TimeSeries", "TextDocument"}


HAND_VIEWS = {("2D", "camera"), ("TimeSeries", "hand speed (m/s) and segments"),
              ("3D", "skills: demonstrations and rollouts (W)"), ("TextDocument", "status"),
              ("TextLog", "voice")}


def test_process_file_has_its_layout_status_and_no_labels(rgbd_runs):
    rrd = rgbd_runs["hrt1_task_1"] / "run.rrd"
    views = {(c, n) for c, n, _ in blueprint_views(rrd)}
    assert views == HAND_VIEWS | {("3D", "world: hand and camera")}
    _, text = values(rrd, "/status", "Text")
    assert text and text[0].startswith("## process")
    assert any("fps" in s for s in text) and any("**last keyword:** grasp" in s for s in text)
    assert any("**last segment:** release" in s for s in text)
    for entity in ("/world/camera/image/landmarks2d", "/world/camera/hand/landmarks3d"):
        _, shown = values(rrd, entity, "ShowLabels")
        assert shown and not any(shown), entity  # names only on hover
    t, _ = values(rrd, "/segments/reach/span0", "Scalar")
    assert t.size == 2 and t[1] > t[0]  # the reach segment's span on the speed plot
    assert not any(p.startswith("/world/robot") for p in columns(rrd))


def test_a_live_both_session_shows_the_robot_status_and_its_layout(tmp_path, figures):
    """`run --mode both` on the demo recording, driving a real sim process over Zenoh on
    loopback: the file has the arm (geometry, poses ≥ 30 Hz over the session), the target
    and tracking error, the status panel, the `both` layout, the skills view, no labels."""
    from lfd_daemon.config import load_config
    from lfd_daemon.logging_rerun.robot import SESSION_JOINT_HZ
    from lfd_daemon.robot.process import SimProcess
    from lfd_daemon.session.runfiles import read_trajectory

    from .daemon_run import DEMO, T_TELEOP, Daemon, write_config

    ep = free_tcp_endpoint()
    cfg = write_config(tmp_path, ep, T_TELEOP)
    with SimProcess(listen=ep, config=cfg):
        d = Daemon(tmp_path, cfg, "--source", str(DEMO), "--mode", "both")
        out = d.session()
        rc, err = d.wait()
    assert rc == 0, err
    rrd = out / "run.rrd"
    t_frames = read_trajectory(out / "trajectory.csv")[:, 0]
    times = assert_robot(rrd, t_frames[-1])
    t_hand = times["/world/robot/links/hand"]
    figures.record("run both: hand pose rate", (t_hand.size - 1) / (t_hand[-1] - t_hand[0]),
                   "Hz", ">= 30")
    figures.record("run both: first pose after first frame", t_hand[0] - t_frames[0], "s",
                   "<= 0.1")
    _, hand = values(rrd, "/world/robot/links/hand", "Translation3D")
    assert np.ptp(np.array(hand), axis=0).max() > 0.05  # the arm moved with the hand
    t, _ = values(rrd, "/world/robot/q/joint1", "Scalar")
    assert np.diff(t).min() >= 1 / SESSION_JOINT_HZ - 1e-6  # joints decimated for the file
    assert (t.size - 1) / (t[-1] - t[0]) >= 30.0  # yet still plotted densely
    t_err, err_mm = values(rrd, "/world/robot/tracking_error", "Scalar")
    assert t_err.size > 100 and np.median(err_mm) < 50.0  # plotted in mm
    _, target = values(rrd, "/world/robot/target", "Position3D")
    # the viewer opens on the `frame` timeline: the arm, its target and its tracking error
    # move there too, over the session's frames
    for entity, component in (("/world/robot/links/hand", "Translation3D"),
                              ("/world/robot/target", "Position3D"),
                              ("/world/robot/tracking_error", "Scalar"),
                              ("/world/robot/q/joint1", "Scalar")):
        on_frames = np.unique(frames(rrd, entity, component))
        figures.record(f"run both: frames with {entity.rsplit('/', 1)[-1]}", on_frames.size,
                       "frames", f">= 0.8 x {t_frames.size}")
        assert on_frames.size >= 0.8 * t_frames.size, entity
    lo = np.asarray(load_config(cfg).robot.workspace_min_m)
    hi = np.asarray(load_config(cfg).robot.workspace_max_m)
    assert target and np.all((np.array(target) >= lo - 1e-6) & (np.array(target) <= hi + 1e-6))
    # the status document: mode, segments, keywords, skills, the robot, the rates
    t_status, text = values(rrd, "/status", "Text")
    doc = "".join(text)
    assert text[0].startswith("## both") and "**segment open:** reach" in text[0]
    for part in ("**segment open:** move/position", "**last segment:** release",
                 "**last keyword:** release", "| reach | 1 |", "| move | 1 |",
                 "| position | 1 |", "armed **yes**", "following **yes**", "fps",
                 "latency p95", "drops", "gripper", "tracking error"):
        assert part in doc, part
    assert len(text) < 4 * t_frames.size  # on change, not a document every frame
    figures.record("run both: status documents", len(text), "docs",
                   f"< 4 x {t_frames.size} frames")
    views = {(c, n) for c, n, _ in blueprint_views(rrd)}
    assert views == HAND_VIEWS | {("3D", "world: hand, camera, robot"),
                                  ("TimeSeries", "tracking error (mm)")}
    for entity in ("/world/camera/image/landmarks2d", "/world/camera/hand/landmarks3d"):
        _, shown = values(rrd, entity, "ShowLabels")
        assert shown and not any(shown), entity
    for name in ("reach", "move", "position"):  # the skills view, from the session's learner
        for part in ("demos", "rollouts"):
            assert static_values(rrd, f"/world/skills/{name}/{part}", "LineStrip3D"), name
    # the camera with its frustum (pinhole) at T_base_camera, in the robot's world
    assert static_values(rrd, "/world/camera/image", "Resolution")
    np.testing.assert_allclose(static_values(rrd, "/world/camera", "Translation3D")[0],
                               np.asarray(T_TELEOP)[:3, 3], atol=1e-6)


def test_a_failure_in_the_robot_logging_thread_reaches_the_caller(tmp_path):
    from lfd_daemon.logging_rerun.robot import RobotLog, RobotSample

    rec = rr.RecordingStream("t")
    rec.save(str(tmp_path / "r.rrd"))
    view = RobotLog(rec, flush_s=0.01).start()
    view.add(RobotSample(0.0, np.zeros(3), 0.08, np.zeros(7), np.zeros(3), np.zeros(3)))
    t_end = time.monotonic() + 5.0
    while view.error is None and time.monotonic() < t_end:  # the thread's next batch
        time.sleep(0.02)
    assert isinstance(view.error, ValueError)  # 3 joint angles for a 7-joint arm
    with pytest.raises(ValueError):
        view.close()


@pytest.mark.parametrize("mode", ["teleop", "learn"])
def test_a_live_teleop_or_learn_session_file_has_its_kinds_layout(mode, tmp_path, figures):
    """`run --mode teleop` (a real sim process over Zenoh on loopback) and `run --mode learn`
    (no robot) on the demo recording, each read back alone: the arm's links with geometry and
    per-frame poses where the kind has a robot (none where it has not), the status document
    of that mode, that kind's layout, the landmark labels hidden."""
    from lfd_daemon.robot.process import SimProcess
    from lfd_daemon.session.runfiles import read_trajectory

    from .daemon_run import DEMO, T_TELEOP, Daemon, write_config

    ep = free_tcp_endpoint()
    cfg = write_config(tmp_path, ep, T_TELEOP)
    robot = mode == "teleop"
    with SimProcess(listen=ep, config=cfg) if robot else contextlib.nullcontext():
        d = Daemon(tmp_path, cfg, "--source", str(DEMO), "--mode", mode)
        out = d.session()
        rc, err = d.wait()
    assert rc == 0, err
    rrd = out / "run.rrd"
    t_frames = read_trajectory(out / "trajectory.csv")[:, 0]
    views = {(c, n) for c, n, _ in blueprint_views(rrd)}
    _, text = values(rrd, "/status", "Text")
    assert text and text[0].startswith(f"## {mode}"), text[:1]
    doc = "".join(text)
    for entity in ("/world/camera/image/landmarks2d", "/world/camera/hand/landmarks3d"):
        _, shown = values(rrd, entity, "ShowLabels")
        assert shown and not any(shown), entity  # names only on hover
    if robot:
        times = assert_robot(rrd, t_frames[-1])
        t_hand = times["/world/robot/links/hand"]
        figures.record("run teleop: hand pose rate",
                       (t_hand.size - 1) / (t_hand[-1] - t_hand[0]), "Hz", ">= 30")
        _, hand = values(rrd, "/world/robot/links/hand", "Translation3D")
        assert np.ptp(np.array(hand), axis=0).max() > 0.05  # the arm moved with the hand
        # teleop learns nothing: no skills view (it would be empty)
        assert views == HAND_VIEWS - {("3D", "skills: demonstrations and rollouts (W)")} | {
            ("3D", "world: hand, camera, robot"), ("TimeSeries", "tracking error (mm)")}
        assert not any(p.startswith("/world/skills") for p in columns(rrd))
        for part in ("armed **yes**", "following **yes**", "holding pose no", "deadman no",
                     "tracking error"):
            assert part in doc, part
    else:
        assert not any(p.startswith("/world/robot") for p in columns(rrd))
        assert views == HAND_VIEWS | {("3D", "world: hand and camera")}
        assert "**last segment:** release" in doc and "| reach | 1 |" in doc
        for name in ("reach", "move", "position"):  # the skills view beside the hand
            for part in ("demos", "rollouts"):
                assert static_values(rrd, f"/world/skills/{name}/{part}", "LineStrip3D"), name
