"""`lfd-daemon execute`: the learned task reproduced on the simulated Panda, over Zenoh with a
sim started for the run, and in-process with --fast."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.skills import learn_task, save_task

from .rrd_read import values
from .test_viewer import check_execute_rrd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "skills"))
from dmp_synth import pick_and_place, profile, turning  # noqa: E402

PICK, PLACE = np.array([0.5, -0.1, 0.02]), np.array([0.45, 0.15, 0.02])


def _execute(skills: Path, out: Path, *extra: str) -> dict:
    rc = main(["execute", str(skills), "--pick", ",".join(map(str, PICK)),
               "--place", ",".join(map(str, PLACE)), "--out", str(out), *extra])
    assert rc == 0
    return json.loads((out / "summary.json").read_text())


def _check(out: Path, s: dict, figures, tag: str) -> None:
    with open(out / "robot.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["t", "target_x", "target_y", "target_z", "ee_x", "ee_y", "ee_z",
                             "gripper_width", "phase"]
    phases = [r["phase"] for r in rows]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == ["reach", "grasp", "move", "position", "release"]
    width = np.array([float(r["gripper_width"]) for r in rows])
    held = np.array([p in ("move", "position") for p in phases])
    assert width[held].max() < 0.06  # closed on the 4 cm box while carrying it
    figures.record(f"{tag} close error", s["close_error_m"] * 1e3, "mm", "<= 10")
    figures.record(f"{tag} open error", s["open_error_m"] * 1e3, "mm", "<= 10")
    figures.record(f"{tag} object error", s["object_error_m"] * 1e3, "mm", "<= 20")
    assert s["close_error_m"] <= 0.01 and s["open_error_m"] <= 0.01
    assert s["object_error_m"] <= 0.02
    assert (out / "run.rrd").stat().st_size > 0


def test_execute_over_zenoh_with_a_started_sim(skills, tmp_path, figures):
    out = tmp_path / "run"
    s = _execute(skills, out)
    assert not s["fast"]
    _check(out, s, figures, "zenoh")
    check_execute_rrd(out / "run.rrd", s["duration_s"], in_process=False)  # the robot drawn


def test_execute_fast_in_process(skills, tmp_path, figures):
    out = tmp_path / "run"
    s = _execute(skills, out, "--fast")
    _check(out, s, figures, "fast")


def test_a_sim_lost_mid_execution_leaves_the_last_output_as_it_was(skills, tmp_path):
    """kill -9 of the sim 2 s into a paced execution: exit 69 with one line. Before, the new
    run.rrd replaced the last one beside that run's robot.csv and summary.json."""
    out = tmp_path / "run"
    _execute(skills, out, "--fast")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    with SimProcess(listen=ep, config=cfg) as sim:
        proc = subprocess.Popen(
            [sys.executable, "-m", "lfd_daemon", "execute", str(skills), "--pick",
             ",".join(map(str, PICK)), "--place", ",".join(map(str, PLACE)), "--out", str(out),
             "--config", str(cfg)], stderr=subprocess.PIPE, text=True)
        time.sleep(2.0)
        assert sim.proc is not None and proc.poll() is None
        sim.proc.kill()
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 69, err
    ours = [ln for ln in err.splitlines() if ln.startswith("lfd-daemon")]
    assert len(ours) == 1 and "is the sim running?" in ours[0], err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml", "run"]  # no staging


@pytest.mark.parametrize("argv, fragment", [
    (["--pick", "1,2"], "--pick"),
    (["--pick", "0.5,0,nan"], "--pick"),
])
def test_bad_points(skills, tmp_path, capsys, argv, fragment):
    rc = main(["execute", str(skills), "--place", "0.4,0.1,0.02", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment in err[0]


def test_missing_skills_file(tmp_path, capsys):
    rc = main(["execute", str(tmp_path / "none.json"), "--pick", "0.5,0,0.02",
               "--place", "0.4,0.1,0.02", "--out", str(tmp_path / "o"), "--fast"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "none.json" in err[0]


def test_execute_skills_learned_from_a_synthetic_recording(synthetic_runs, tmp_path, figures):
    """synth → process (transcript) → skills.json → execute on the sim over Zenoh."""
    skills = synthetic_runs["one", "transcript"] / "skills.json"
    learned = json.loads((synthetic_runs["one", "transcript"] / "summary.json").read_text())
    assert set(learned["skills"]) == {"reach", "move", "position"}
    # the session attached the tracked hand's orientation: every skill has an orientation
    # part and each demonstration its own start and goal orientation (not the identity)
    data = json.loads(skills.read_text())
    assert data["version"] == 2
    for name in ("reach", "move", "position"):
        entry = data["skills"][name]
        assert np.all(np.isfinite(entry["orientation"]["weights"]))
        for r in entry["demos"]:
            for key in ("start_quat", "goal_quat"):
                q = np.array(r[key])
                assert abs(np.linalg.norm(q) - 1) < 1e-9 and abs(abs(q[0]) - 1) > 1e-3
    with np.load(skills.parent / "demos" / "000.npz") as z:
        assert {"reach_quat", "move_quat", "position_quat"} <= set(z.files)
    out = tmp_path / "run"
    s = _execute(skills, out)
    _check(out, s, figures, "synthetic")


def test_points_outside_the_workspace_are_refused(skills, tmp_path, capsys):
    rc = main(["execute", str(skills), "--pick", "2,0,0.02", "--place", "0.45,0.15,0.02",
               "--out", str(tmp_path / "o"), "--fast"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "workspace" in err[0]


@pytest.fixture(scope="module")
def turning_skills(tmp_path_factory) -> Path:
    """A demonstration whose hand turns: 10° → 25° on the reach, then by −20° while it
    carries the object, and tilts by up to 8° on the way; seen by a camera turned against W."""
    T = np.array([[0.0, 0.0, 1.0, -0.3], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.6],
                  [0.0, 0.0, 0.0, 1.0]])

    def yaw_deg(t: np.ndarray) -> np.ndarray:  # grasp at 1.0 s, transport 1.3 .. 2.7 s
        reach = profile(np.clip(t, 0.0, 1.0))[0]
        carry = profile(np.clip((t - 1.3) / 1.4, 0.0, 1.0))[0]
        return 10.0 + 15.0 * reach - 20.0 * carry

    segs = turning(pick_and_place(np.array([0.3, 0.0, 0.35]), np.array([0.45, -0.15, 0.02]),
                                  np.array([0.5, 0.2, 0.02]), T_base_cam=T),
                   lambda t: np.radians(yaw_deg(t)), np.radians(8.0), T)
    task, _ = learn_task(segs, T)
    assert task.skills["move"].yaw_change() + task.skills["position"].yaw_change() == (
        pytest.approx(np.radians(-20.0), abs=1e-6))
    path = tmp_path_factory.mktemp("turning") / "skills.json"
    save_task(task, path)
    return path


def _turned(skills: Path, out: Path, *extra: str) -> dict:
    rc = main(["execute", str(skills), "--pick", ",".join(map(str, PICK)) + ",30",
               "--place", ",".join(map(str, PLACE)) + ",-45", "--out", str(out), *extra])
    assert rc == 0
    return json.loads((out / "summary.json").read_text())


def _check_turned(out: Path, s: dict, figures, tag: str) -> None:
    """Object within 10 mm and 5° of the place pose, grasped across its 4 cm side (the long
    side is 8 cm, the gripper's full opening), the gripper pointing down all the way."""
    assert s["pick_yaw_deg"] == 30.0 and s["place_yaw_deg"] == -45.0
    figures.record(f"{tag} turned box: object position error", s["object_error_m"] * 1e3,
                   "mm", "<= 10")
    figures.record(f"{tag} turned box: object yaw error", s["object_yaw_error_deg"], "deg",
                   "<= 5")
    assert s["object_error_m"] <= 0.01 and s["object_yaw_error_deg"] <= 5.0
    with open(out / "robot.csv") as f:
        rows = list(csv.DictReader(f))
    width = np.array([float(r["gripper_width"]) for r in rows])
    held = np.array([r["phase"] in ("move", "position") for r in rows])
    assert width[held].max() < 0.05  # across the narrow side (about 4 cm)


def test_execute_a_turned_box_fast(turning_skills, tmp_path, figures, monkeypatch):
    """The box at yaw 30°, set down at yaw −45°: in-process, every 1 kHz step checked."""
    from lfd_daemon.execution import run

    cfg = load_config(None)
    tilts, turned = [], []
    real_send = run.InProcessRobot.send

    def send(self, target, t_plan):
        s = real_send(self, target, t_plan)
        rel = qt.mul(s.ee_quat_wxyz, qt.conj(cfg.robot.gripper_down_quat_wxyz))
        twist, swing = qt.swing_twist(rel, np.array([0.0, 0.0, 1.0]))
        tilts.append(float(swing))
        turned.append(float(twist))
        return s

    monkeypatch.setattr(run.InProcessRobot, "send", send)
    out = tmp_path / "run"
    s = _turned(turning_skills, out, "--fast")
    _check_turned(out, s, figures, "fast")
    tilt = np.degrees(max(tilts))
    figures.record("fast turned box: gripper tilt from down (max)", tilt, "deg",
                   f"<= {cfg.teleop.max_tilt_deg:g}")
    assert tilt <= cfg.teleop.max_tilt_deg
    assert np.degrees(max(np.abs(turned))) > 40  # it did turn (to −45° mod 180°)
    check_execute_rrd(out / "run.rrd", s["duration_s"], in_process=True)
    _, quat = values(out / "run.rrd", "/world/scene/object", "RotationQuat")  # drawn turned
    drawn = [np.degrees(float(qt.swing_twist(np.r_[q[3], q[:3]], np.array([0, 0, 1.0]))[0]))
             for q in (quat[0], quat[-1])]
    assert abs(drawn[0] - 30) < 1 and abs((drawn[1] + 45 + 90) % 180 - 90) < 5


def test_execute_a_turned_box_over_zenoh(turning_skills, tmp_path, figures):
    """The same on the paced path: a started sim lays the box turned and reports its pose."""
    out = tmp_path / "run"
    s = _turned(turning_skills, out)
    assert not s["fast"]
    _check_turned(out, s, figures, "zenoh")


@pytest.mark.parametrize("argv, fragment", [
    (["--pick", "0.5,-0.1,0.02,north"], "--pick"),
    (["--pick", "0.5,-0.1,0.02,inf"], "the yaw must be a finite angle"),
    (["--place", "0.45,0.15,0.02,720"], "--place"),
])
def test_bad_yaws(skills, tmp_path, capsys, argv, fragment):
    base = {"--pick": "0.5,-0.1,0.02", "--place": "0.45,0.15,0.02"}
    base[argv[0]] = argv[1]
    rc = main(["execute", str(skills), *[x for kv in base.items() for x in kv], "--out",
               str(tmp_path / "o"), "--fast"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment in err[0] and err[0].startswith(
        "lfd-daemon: error: ")
    assert not (tmp_path / "o").exists()
