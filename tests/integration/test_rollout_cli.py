"""`lfd-daemon rollout` end to end: a skills.json learned from synthetic segments, rolled out
through the command line to CSV; bad arguments and bad skills files exit 2 with one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.cli import main
from lfd_daemon.messages import Segment
from lfd_daemon.skills import learn_task, load_task, save_task
from lfd_daemon.skills.orientation import yaw

T_BASE_CAM = np.array(
    [[0.0, 0.0, 1.0, -0.3], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.6], [0.0, 0.0, 0.0, 1.0]]
)


def _motion(start, goal, tau: float):
    """t, pos, vel of a rest-to-rest minimum-jerk motion with a bump, in W."""
    t = np.linspace(0.0, tau, int(tau * 100) + 1)
    s = t / tau
    mj, mjd = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / tau
    b, bd = 64 * s**3 * (1 - s) ** 3, 64 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2) / tau
    d, up = np.asarray(goal) - np.asarray(start), np.array([0.0, 0.0, 0.08])
    return t, start + np.outer(mj, d) + np.outer(b, up), np.outer(mjd, d) + np.outer(bd, up)


def _segment(label: str, t0: float, t, pos, vel) -> Segment:
    """As the segmenter emits it: in camera frame C."""
    R, p = T_BASE_CAM[:3, :3], T_BASE_CAM[:3, 3]
    return Segment(label, t0 + t[0], t0 + t[-1], 0, t0 + t, (pos - p) @ R, vel @ R)


@pytest.fixture(scope="module")
def skills(tmp_path_factory) -> Path:
    home, pick, place = np.array([0.3, 0.0, 0.35]), np.array([0.45, -0.15, 0.05]), np.array(
        [0.5, 0.2, 0.08])
    t, pos, vel = _motion(pick, place, 1.4)
    k = 91  # move for the first 0.91 s, past the speed peak; position from there
    segs = [
        _segment("reach", 0.0, *_motion(home, pick, 1.0)),
        Segment("grasp", 1.0, 1.0),
        _segment("move", 1.3, t[: k + 1], pos[: k + 1], vel[: k + 1]),
        _segment("position", 1.3, t[k:], pos[k:], vel[k:]),
        Segment("release", 2.9, 2.9),
    ]
    task, notices = learn_task(segs, T_BASE_CAM)
    assert [n.kind for n in notices] == ["skill_updated"] * 3
    path = tmp_path_factory.mktemp("run") / "skills.json"
    save_task(task, path)
    return path


def _read(path: Path) -> np.ndarray:
    with open(path) as f:
        assert f.readline().strip() == "t,x,y,z,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz"
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_rollout_through_the_console_script(skills, tmp_path, figures):
    out = tmp_path / "reach.csv"
    goal = np.array([0.55, 0.1, 0.12])
    script = Path(sys.executable).with_name("lfd-daemon")
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "lfd_daemon"]
    r = subprocess.run(
        [*cmd, "rollout", str(skills), "--skill", "reach",
         "--start=-0.1,0.2,0.3", "--goal", ",".join(map(str, goal)), "--out", str(out)],
        capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    rows = _read(out)
    assert rows.shape[1] == 14
    t, pos, vel = rows[:, 0], rows[:, 1:4], rows[:, 4:7]
    assert t[0] == 0.0 and np.allclose(np.diff(t), 1e-3)
    assert np.array_equal(pos[0], [-0.1, 0.2, 0.3])
    err = float(np.linalg.norm(pos[-1] - goal))
    figures.record("cli_reach_goal_err_mm", err * 1e3, "mm", "< 1")
    assert err < 1e-3 and np.linalg.norm(vel[-1]) < 1e-3  # settled, as DESIGN.md defines
    assert 1.0 - 1e-9 <= t[-1] <= 2.0 + 1e-9  # demonstrated 1 s, plus at most 1 s to settle
    # velocities are the rollout's own: consistent with the positions
    assert np.allclose(np.diff(pos, axis=0) / 1e-3, vel[1:], atol=1e-9)


def test_move_with_goal_velocity_and_duration(skills, tmp_path, capsys, figures):
    out = tmp_path / "move.csv"
    gv = np.array([0.25, -0.1, 0.05])
    rc = main(["rollout", str(skills), "--skill", "move", "--start", "0.4,0.0,0.1",
               "--goal", "0.6,0.2,0.2", "--goal-velocity", ",".join(map(str, gv)),
               "--duration", "1.2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rows = _read(out)
    assert rows[-1, 0] == pytest.approx(1.2, abs=1e-12) and len(rows) == 1201
    p_err = float(np.linalg.norm(rows[-1, 1:4] - [0.6, 0.2, 0.2]))
    v_err = float(np.linalg.norm(rows[-1, 4:7] - gv))
    figures.record("cli_move_goal_err_mm", p_err * 1e3, "mm", "< 1")
    figures.record("cli_move_final_vel_err_mps", v_err, "m/s", "< 0.01")
    assert p_err < 1e-3 and v_err < 0.01
    # the defaults: the demonstrations' duration and goal velocity, mapped onto the new goal
    rc = main(["rollout", str(skills), "--skill", "position", "--start", "0.4,0.0,0.1",
               "--goal", "0.6,0.2,0.2", "--out", str(out)])
    assert rc == 0
    assert np.linalg.norm(_read(out)[-1, 1:4] - [0.6, 0.2, 0.2]) < 1e-3


def _one_line_error(capsys, argv, fragment):
    rc = main(argv)
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert rc == 2, cap.err
    assert len(err) == 1, err
    assert err[0].startswith("lfd-daemon: error: ")
    assert fragment in err[0], err[0]


def _args(skills, out, **over):
    a = {"--skill": "reach", "--start": "0.4,0.0,0.1", "--goal": "0.6,0.2,0.2", "--out": out}
    a.update(over)
    argv = ["rollout", str(skills)]
    for k, v in a.items():
        if v is not None:
            argv += [k, str(v)]
    return argv


@pytest.mark.parametrize(("over", "fragment"), [
    ({"--start": "1,2"}, "--start '1,2'"),
    ({"--start": "a,b,c"}, "expected three numbers"),
    ({"--goal": "nan,0,0"}, "three finite numbers"),
    ({"--goal": "1,2,inf"}, "three finite numbers"),
    ({"--goal": "1e300,0,0"}, "--goal '1e300,0,0': each of X,Y,Z must be in [-10, 10] m"),
    ({"--start": "20,0,0"}, "--start '20,0,0': each of X,Y,Z must be in [-10, 10] m"),
    ({"--goal-velocity": "1,2"}, "--goal-velocity"),
    ({"--skill": "grasp"}, "valid are reach, move, position"),
    ({"--skill": "wave"}, "--skill 'wave'"),
    ({"--goal-velocity": "0.1,0,0"}, "takes no goal velocity"),
    ({"--duration": "-1"}, "expected a duration in (0, 60] s"),
    ({"--duration": "0"}, "expected a duration in (0, 60] s"),
    ({"--duration": "1e6"}, "expected a duration in (0, 60] s"),
    ({"--duration": "soon"}, "expected seconds"),
    ({"--goal": None}, "--goal"),
    ({"--out": "/nonexistent-dir/x.csv"}, "not a file in an existing directory"),
])
def test_bad_arguments(skills, tmp_path, capsys, over, fragment):
    _one_line_error(capsys, _args(skills, tmp_path / "o.csv", **over), fragment)
    assert not (tmp_path / "o.csv").exists()


def test_a_huge_duration_in_the_skills_file_exits_2(skills, tmp_path, capsys):
    """It made rollout allocate ~24 GB per array (1e9 s at 1 kHz) and die with a traceback."""
    data = json.loads(skills.read_text())
    data["skills"]["reach"]["demos"][0]["duration_s"] = 1e9
    bad = tmp_path / "skills.json"
    bad.write_text(json.dumps(data))
    _one_line_error(capsys, _args(bad, tmp_path / "o.csv"),
                    "reach.duration_s = 1000000000.0: must be in (0, 120] s")
    assert not (tmp_path / "o.csv").exists()


def test_a_rollout_that_is_not_finite_is_not_written(skills, tmp_path, capsys, monkeypatch):
    """The guard before the CSV (the real rollouts above are finite)."""
    from lfd_daemon.skills.skill import Skill

    real = Skill.rollout

    def nan_rollout(self, *a, **kw):
        ro = real(self, *a, **kw)
        ro.pos[len(ro.pos) // 2] = np.nan
        return ro

    monkeypatch.setattr(Skill, "rollout", nan_rollout)
    _one_line_error(capsys, _args(skills, tmp_path / "o.csv"), "is not finite; nothing written")
    assert not (tmp_path / "o.csv").exists()


def test_out_is_a_directory(skills, tmp_path, capsys):
    _one_line_error(capsys, _args(skills, tmp_path), "not a file")


@pytest.mark.parametrize(("content", "fragment"), [
    (None, "skills file not found"),
    (b"", "cannot read skills file"),
    (b'{"version": 1, "frame": "base", "dmp": ', "cannot read skills file"),
    (b"\x89PNG\r\n\x1a\n\x00\x00garbage", "cannot read skills file"),
    (b'{"version": 3, "frame": "base"}', "unsupported skills file"),
    (b'{"version": 2, "frame": "base"}', "is malformed"),
    (b'{"version": 1, "frame": "base"}', "is malformed"),
    (b'["reach"]', "is malformed"),
])
def test_missing_or_corrupt_skills_file(tmp_path, capsys, content, fragment):
    path = tmp_path / "skills.json"
    if content is not None:
        path.write_bytes(content)
    _one_line_error(capsys, _args(path, tmp_path / "o.csv"), fragment)
    assert not (tmp_path / "o.csv").exists()


def test_damaged_statistics_and_missing_demos(skills, tmp_path, capsys):
    data = json.loads(skills.read_text())
    data["skills"]["move"]["statistics"]["A"][3][3] = None  # NaN-like hole
    bad = tmp_path / "skills.json"
    bad.write_text(json.dumps(data))
    _one_line_error(capsys, _args(bad, tmp_path / "o.csv", **{"--skill": "move"}),
                    "move.statistics.A")
    bad.write_text(skills.read_text())  # no demos/ beside it
    _one_line_error(capsys, _args(bad, tmp_path / "o.csv"), "000.npz")


def test_skill_that_learned_nothing(skills, tmp_path, capsys):

    task = load_task(skills)
    task.reset("move")
    path = tmp_path / "skills.json"
    save_task(task, path)
    _one_line_error(capsys, _args(path, tmp_path / "o.csv", **{"--skill": "move"}),
                    "has not absorbed any demonstration")


def _yaw_deg(rows: np.ndarray) -> np.ndarray:
    return np.degrees(yaw(rows[:, 7:11]))


def test_rollout_with_yaws(skills, tmp_path, capsys):
    """The orientation columns: from the start yaw to the goal yaw, the gripper pointing down
    (these demonstrations did not turn the hand, so nothing tilts it on the way)."""
    out = tmp_path / "reach.csv"
    rc = main(_args(skills, out, **{"--start": "0.4,0.0,0.1,30", "--goal": "0.6,0.2,0.2,-45"}))
    assert rc == 0, capsys.readouterr().err
    rows = _read(out)
    y = _yaw_deg(rows)
    assert abs(y[0] - 30) < 1e-9 and abs(y[-1] + 45) < 0.5
    assert np.allclose(np.linalg.norm(rows[:, 7:11], axis=1), 1.0)
    tilt = np.degrees(qt.swing_twist(qt.mul(rows[:, 7:11], qt.conj([0.0, 1.0, 0.0, 0.0])),
                                     np.array([0.0, 0.0, 1.0]))[1])
    assert tilt.max() < 1e-6
    # angular velocities are the rollout's own: about z, consistent with the yaw
    w = rows[:, 11:14]
    assert np.abs(w[:, :2]).max() < 1e-9
    assert np.allclose(np.radians(np.diff(y)) / 1e-3, w[1:, 2], atol=1e-6)
    # without a goal yaw, the skill's learned turn (none here) from the start yaw
    rc = main(_args(skills, out, **{"--start": "0.4,0.0,0.1,30"}))
    assert rc == 0
    assert np.abs(_yaw_deg(_read(out)) - 30).max() < 1e-6


@pytest.mark.parametrize(("over", "fragment"), [
    ({"--start": "0.4,0,0.1,north"}, "expected X,Y,Z[,YAW_DEG]"),
    ({"--goal": "0.4,0,0.1,nan"}, "the yaw must be a finite angle in [-360, 360] degrees"),
    ({"--goal": "0.4,0,0.1,1e9"}, "the yaw must be a finite angle"),
    ({"--goal": "0.4,0,0.1,10,2"}, "--goal '0.4,0,0.1,10,2': expected X,Y,Z[,YAW_DEG]"),
])
def test_bad_yaws(skills, tmp_path, capsys, over, fragment):
    _one_line_error(capsys, _args(skills, tmp_path / "o.csv", **over), fragment)
    assert not (tmp_path / "o.csv").exists()


def test_a_version_1_skills_file_loads_without_orientation(skills, tmp_path):
    """Files written before the orientation: the same position skills, and demonstrations
    that turned the hand by nothing (identity orientation, zero orientation weights)."""
    data = json.loads(skills.read_text())
    data["version"] = 1
    for entry in data["skills"].values():
        entry.pop("orientation", None)
        for r in entry.get("demos", []):
            del r["start_quat"], r["goal_quat"]
    del data["orientation_frame"]
    old = tmp_path / "skills.json"
    old.write_text(json.dumps(data))
    (tmp_path / "demos").symlink_to(skills.parent / "demos")
    back, new = load_task(old), load_task(skills)
    for name in ("reach", "move", "position"):
        assert np.array_equal(back.skills[name].weights, new.skills[name].weights)
        assert not back.skills[name].orientation.weights.any()
        assert all(np.array_equal(r.start_quat, [1, 0, 0, 0]) for r in back.skills[name].records)
        assert back.skills[name].yaw_change() == 0.0


@pytest.mark.parametrize(("where", "value", "fragment"), [
    ("start_quat", [0.5, 0.5, 0.5, 0.6], "reach.start_quat"),
    ("goal_quat", [1.0, 0.0, float("nan"), 0.0], "reach.goal_quat"),
    ("b", 1e30, "reach.orientation.statistics.b"),
])
def test_bad_orientation_in_the_skills_file_exits_2(skills, tmp_path, capsys, where, value,
                                                     fragment):
    data = json.loads(skills.read_text())
    reach = data["skills"]["reach"]
    if where == "b":
        reach["orientation"]["b"][0][0] = value
    else:
        reach["demos"][0][where] = value
    bad = tmp_path / "skills.json"
    bad.write_text(json.dumps(data).replace("NaN", "null"))
    (tmp_path / "demos").symlink_to(skills.parent / "demos")
    _one_line_error(capsys, _args(bad, tmp_path / "o.csv"), fragment)
