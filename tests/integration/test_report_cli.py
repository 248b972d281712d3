"""`lfd-daemon report RUN_DIR`: PNG figures from a run directory whose files were written by
the project's own writers (trajectory.csv, segments.json, skills.json) from a synthetic
pick-and-place; bad run directories exit 2 with one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.files import atomic_write_json
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import HandState, Segment
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER, TrajectoryWriter
from lfd_daemon.skills import learn_task, save_task

T_BASE_CAM = np.array(
    [[0.0, 0.0, 1.0, -0.3], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.6], [0.0, 0.0, 0.0, 1.0]]
)
FPS = 30.0
FIGURES = ["trajectory_x.png", "speed_split.png", "skill_reach.png", "skill_move.png",
           "skill_position.png", "move_final_velocity.png"]


def _path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index tip in W: reach home -> pick (0-1 s), pause, transport pick -> place (1.3-2.7 s),
    pause; minimum-jerk legs with a lift."""
    home, pick, place = (np.array(p) for p in ([0.3, 0.0, 0.35], [0.45, -0.15, 0.05],
                                               [0.5, 0.2, 0.08]))
    pos, vel = np.empty((len(t), 3)), np.empty((len(t), 3))
    for i, ti in enumerate(t):
        a, b, t0, tau = (home, pick, 0.0, 1.0) if ti < 1.15 else (pick, place, 1.3, 1.4)
        s = min(max((ti - t0) / tau, 0.0), 1.0)
        mj, mjd = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / tau
        bump, bumpd = 64 * s**3 * (1 - s) ** 3, 192 * (s**2 * (1 - s) ** 3 - s**3 * (1 - s) ** 2)
        lift = np.array([0.0, 0.0, 0.1])
        pos[i] = a + mj * (b - a) + bump * lift
        vel[i] = mjd * (b - a) + bumpd / tau * lift
    return pos, vel


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    t = np.arange(0.0, 3.2, 1.0 / FPS)
    pos_w, vel_w = _path(t)
    R, p = T_BASE_CAM[:3, :3], T_BASE_CAM[:3, 3]
    pos_c, vel_c = (pos_w - p) @ R, vel_w @ R
    lost = (t > 2.95) & (t < 3.05)  # the hand leaves the view for a moment
    writer = TrajectoryWriter(out / "trajectory.csv")
    for i, ti in enumerate(t):
        writer.write(HandState(i, float(ti), not lost[i], pos_c[i], vel_c[i],
                               np.tile(pos_c[i], (21, 1)), False),
                     RotationOutput(np.array([1.0, 0, 0, 0]), np.zeros(3), True, False, True))
    writer.close()

    def cut(label: str, t0: float, t1: float) -> Segment:
        k = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        return Segment(label, float(t[k][0]), float(t[k][-1]), 0, t[k], pos_c[k], vel_c[k])

    segs = [cut("reach", 0.0, 1.0), Segment("grasp", 1.0, 1.0), cut("move", 1.3, 2.2),
            cut("position", 2.2, 2.7), Segment("release", 2.9, 2.9)]
    atomic_write_json(out / "segments.json", [segment_record(s) for s in segs])
    task, notices = learn_task(segs, T_BASE_CAM)
    assert [n.kind for n in notices] == ["skill_updated"] * 3
    save_task(task, out / "skills.json")
    return out


def _check_png(path: Path) -> None:
    import matplotlib.image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(path)
    assert img.shape[0] >= 300 and img.shape[1] >= 800
    assert float(img[..., :3].std()) > 0.05  # something was drawn


def test_report_writes_the_figures(run_dir, capsys, figures):
    rc = main(["report", str(run_dir)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    listed = [Path(line).name for line in cap.out.split()]
    assert listed == FIGURES
    for name in FIGURES:
        _check_png(run_dir / name)
    figures.record("report_pngs", len(listed), "", "= 6")


def test_report_without_skills(run_dir, tmp_path, capsys):
    for name in ("trajectory.csv", "segments.json"):
        shutil.copy(run_dir / name, tmp_path / name)
    assert main(["report", str(tmp_path)]) == 0
    assert [Path(line).name for line in capsys.readouterr().out.split()] == FIGURES[:2]


def _one_line_error(capsys, argv, fragment):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1, err
    assert err[0].startswith("lfd-daemon: error: ") and fragment in err[0], err[0]


@pytest.mark.parametrize(("name", "content", "fragment"), [
    ("trajectory.csv", None, "run file missing"),
    ("trajectory.csv", "t,x,y\n0,1,2\n", "header"),
    ("trajectory.csv", "t,x,y,z,vx,vy,vz,valid\n0,1,2,3,4,5,6,1\n", "header"),  # before 6-DoF
    ("trajectory.csv", f"{TRAJECTORY_HEADER}\n", "no rows"),
    ("trajectory.csv", f"{TRAJECTORY_HEADER}\n0,1,2\n", "expected rows of 15"),
    ("trajectory.csv", f"{TRAJECTORY_HEADER}\n0,1,2,x,4,5,6,1,1,0,0,0,0,0,0\n", "trajectory.csv"),
    ("segments.json", None, "run file missing"),
    ("segments.json", "[{", "segments.json"),
    ("segments.json", '[{"label": "move", "t_start": "soon", "t_end": 2}]', "expected a list"),
    ("segments.json", '{"label": "move"}', "expected a list"),
    ("skills.json", '{"version": 1}', "skills"),
    ("skills.json", "garbage", "cannot read skills file"),
])
def test_bad_run_directory(run_dir, tmp_path, capsys, name, content, fragment):
    for f in ("trajectory.csv", "segments.json", "skills.json"):
        shutil.copy(run_dir / f, tmp_path / f)
    shutil.copytree(run_dir / "demos", tmp_path / "demos")
    if content is None:
        (tmp_path / name).unlink()
    else:
        (tmp_path / name).write_text(content)
    _one_line_error(capsys, ["report", str(tmp_path)], fragment)
    assert not list(tmp_path.glob("*.png"))


def test_missing_run_directory(tmp_path, capsys):
    _one_line_error(capsys, ["report", str(tmp_path / "nope")], "run directory not found")


def test_segments_json_rows_are_the_projects(run_dir):
    rows = json.loads((run_dir / "segments.json").read_text())
    assert [r["label"] for r in rows] == ["reach", "grasp", "move", "position", "release"]
