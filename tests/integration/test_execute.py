"""`lfd-daemon execute`: the learned task reproduced on the simulated Panda, over Zenoh with a
sim started for the run, and in-process with --fast."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.skills import learn_task, save_task

from .test_viewer import check_execute_rrd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "skills"))
from dmp_synth import pick_and_place  # noqa: E402

PICK, PLACE = np.array([0.5, -0.1, 0.02]), np.array([0.45, 0.15, 0.02])


@pytest.fixture(scope="module")
def skills(tmp_path_factory) -> Path:
    """A task learned from a demonstration at another pick and place."""
    segs = pick_and_place(np.array([0.3, 0.0, 0.35]), np.array([0.45, -0.15, 0.02]),
                          np.array([0.5, 0.2, 0.02]))
    task, _ = learn_task(segs, np.eye(4))
    path = tmp_path_factory.mktemp("skills") / "skills.json"
    save_task(task, path)
    return path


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
    out = tmp_path / "run"
    s = _execute(skills, out)
    _check(out, s, figures, "synthetic")


def test_points_outside_the_workspace_are_refused(skills, tmp_path, capsys):
    rc = main(["execute", str(skills), "--pick", "2,0,0.02", "--place", "0.45,0.15,0.02",
               "--out", str(tmp_path / "o"), "--fast"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "workspace" in err[0]
