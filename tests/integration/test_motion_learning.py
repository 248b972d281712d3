"""A motion skill from four seeded S demonstrations through the depth path, against the true S.

synth --path s (four seeds) → `lfd-daemon process` → trajectory.csv → `lfd-daemon motion
learn`. Evaluation set: seeds 101-104 on 11k_m_dorsal_open.jpg; the pipeline's settings were
looked at only on seeds 1-4 with 11k_f_palmar_open.jpg (nothing was tuned: the smoother and
the DMP keep their configured values).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER, read_trajectory
from lfd_daemon.skills import DmpParams
from lfd_daemon.skills.motion import TrackRules, from_dict, learn_motion, track_demo
from lfd_daemon.skills.shape import chord_overshoot, shape_error

from .rrd_read import assert_robot, blueprint_views, values
from .test_viewer import EXECUTE_VIEWS

SEEDS = (101, 102, 103, 104)
PHOTO = "11k_m_dorsal_open.jpg"
START = np.array([0.35, -0.2, 0.2])
GOALS = {"longer and turned": np.array([0.55, 0.2, 0.35]),
         "reversed in x": np.array([0.15, 0.2, 0.35]),
         "zero in z": np.array([0.55, 0.2, 0.2])}


@pytest.fixture(scope="module")
def demos(shared, tmp_path_factory):
    root = tmp_path_factory.mktemp("motion")
    runs, truths = [], []
    for s in SEEDS:
        rec, run = root / f"s{s}", root / f"r{s}"
        assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--path", "s",
                     "--out", str(rec), "--seed", str(s), "--no-audio"]) == 0
        assert main(["process", "--source", str(rec), "--out", str(run)]) == 0
        runs.append(run)
        truths.append(json.loads((rec / "truth.json").read_text())["motion"])
    out = root / "motions.json"
    assert main(["motion", "learn", "s", *map(str, runs), "--out", str(out)]) == 0
    return root, runs, truths, out


def _demo(run):
    T = np.asarray(load_config().calibration.T_base_camera, float)
    return track_demo(read_trajectory(run / "trajectory.csv"), T, 200, TrackRules())


def test_four_demonstrations_learn_the_true_s_better_than_any_one(demos, figures):
    _, runs, truths, out = demos
    true = np.array(truths[0]["true_path_xyz"])  # every seed's true path is this S, placed
    for m in truths[1:]:
        assert shape_error(np.array(m["true_path_xyz"]), true) < 1e-6
    sk = from_dict(json.loads(out.read_text()), str(out))["s"]
    assert sk.count == 4
    r0 = sk.records[0]
    learned = shape_error(sk.rollout(r0.start, r0.goal).pos, true)
    figures.record("S from 4 demos: shape error", 100 * learned, "% of length", "<= 3")
    ds = [_demo(r) for r in runs]
    single = [shape_error(d.pos, true) for d in ds]
    for s, e, m in zip(SEEDS, single, truths, strict=True):
        figures.record(f"demo seed {s} (amplitude ×{m['amplitude'] / 0.2:.3f}): shape error",
                       100 * e, "% of length")
    for k in range(1, 5):  # the report's claim that repetition improves the shape
        sk_k = learn_motion("s", ds[:k], DmpParams())
        e = shape_error(sk_k.rollout(ds[0].pos[0], ds[0].pos[-1]).pos, true)
        figures.record(f"S learned from {k} demo(s): shape error", 100 * e, "% of length")
    assert learned <= 0.03
    assert learned < min(single)


@pytest.mark.parametrize("goal", list(GOALS))
def test_the_learned_s_scales_to_new_start_and_goal_keeping_its_shape(demos, goal, figures):
    _, runs, truths, out = demos
    sk = from_dict(json.loads(out.read_text()), str(out))["s"]
    r0 = sk.records[0]
    ref = sk.rollout(r0.start, r0.goal).pos
    g = GOALS[goal]
    ro = sk.rollout(START, g).pos
    true = np.array(truths[0]["true_path_xyz"])
    err, over = shape_error(ro, ref), chord_overshoot(ro, START, g)
    err_true = shape_error(ro, true)
    figures.record(f"{goal}: shape error vs learned", 100 * err, "% of length", "<= 1")
    figures.record(f"{goal}: shape error vs true S", 100 * err_true, "% of length", "<= 1")
    figures.record(f"{goal}: overshoot", 100 * over, "% of displacement", "<= 5")
    assert err <= 0.01 and err_true <= 0.01 and over <= 0.05
    assert np.linalg.norm(ro[-1] - g) < 2e-3
    # beside it, movement_primitives' DMP from the first demonstration, scaled per axis
    mp = pytest.importorskip("movement_primitives.dmp")
    d = _demo(runs[0])
    dmp = mp.DMP(n_dims=3, execution_time=d.duration_s, dt=0.01, n_weights_per_dim=50)
    dmp.imitate(d.t_s, d.pos)
    dmp.configure(start_y=START, goal_y=g)
    _, y = dmp.open_loop()
    figures.record(f"{goal}: movement_primitives DMP shape error vs true S",
                   100 * shape_error(y, true), "% of length")
    figures.record(f"{goal}: movement_primitives DMP overshoot",
                   100 * chord_overshoot(y, START, g), "% of displacement")


def test_further_demonstrations_are_absorbed_into_the_file(demos, tmp_path):
    _, runs, _, out = demos
    f = tmp_path / "m.json"
    assert main(["motion", "learn", "s", str(runs[0]), str(runs[1]), "--out", str(f)]) == 0
    assert main(["motion", "learn", "s", str(runs[2]), str(runs[3]), "--out", str(f)]) == 0
    assert main(["motion", "learn", "c", str(runs[0]), "--out", str(f)]) == 0
    both = from_dict(json.loads(f.read_text()), str(f))
    at_once = from_dict(json.loads(out.read_text()), str(out))["s"]
    assert both["s"].count == 4 and both["c"].count == 1
    np.testing.assert_allclose(both["s"].weights, at_once.weights, rtol=1e-9, atol=1e-12)


def _one_line(capsys, rc: int, text: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("lfd-daemon: error:"), err
    assert text in err[0], err


def test_bad_input_exits_2_with_one_line_and_writes_nothing(demos, tmp_path, capsys):
    _, runs, _, _ = demos
    out = tmp_path / "m.json"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "trajectory.csv").write_text(TRAJECTORY_HEADER + "\n")
    _one_line(capsys, main(["motion", "learn", "s", str(empty), "--out", str(out)]), "empty")
    short = tmp_path / "short"
    short.mkdir()
    rows = read_trajectory(runs[0] / "trajectory.csv")[:5]
    np.savetxt(short / "trajectory.csv", rows, delimiter=",", header=TRAJECTORY_HEADER,
               comments="")
    _one_line(capsys, main(["motion", "learn", "s", str(short), "--out", str(out)]),
              "valid samples")
    _one_line(capsys, main(["motion", "learn", "s", str(tmp_path), "--out", str(out)]),
              "no trajectory.csv")
    _one_line(capsys, main(["motion", "learn", "a/b", str(runs[0]), "--out", str(out)]),
              "motion name")
    (tmp_path / "bad.json").write_text("{}")
    _one_line(capsys, main(["motion", "learn", "s", str(runs[0]), "--out",
                            str(tmp_path / "bad.json")]), "not a motion skills file")
    assert not out.exists()


def test_execute_motion_paced_over_zenoh_tracks_it_on_the_robots_clock(demos, tmp_path, figures):
    """The default: a sim process started for the run, the targets over Zenoh on its clock.
    robot.csv's TCP is the robot's at each target's time, so the RMS is the path at t against
    the TCP at t (recomputed here from the file)."""
    import csv

    _, _, _, out = demos
    ex = tmp_path / "ex"
    goal = GOALS["longer and turned"]
    assert main(["execute", str(out), "--motion", "s", "--start", ",".join(map(str, START)),
                 "--goal", ",".join(map(str, goal)), "--out", str(ex)]) == 0
    s = json.loads((ex / "summary.json").read_text())
    with open(ex / "robot.csv") as f:
        rows = list(csv.DictReader(f))
    m = np.array([r["phase"] == "motion" for r in rows])
    xyz = [np.array([[float(r[f"{k}_{a}"]) for a in "xyz"] for r in rows]) for k in ("target",
                                                                                    "ee")]
    err = np.linalg.norm(xyz[0] - xyz[1], axis=1)[m]
    assert np.sqrt(np.mean(err**2)) == pytest.approx(s["tracking_error_rms_m"], rel=1e-9)
    speed = np.linalg.norm(np.diff(xyz[0][m], axis=0), axis=1).max() / 0.01
    figures.record("execute --motion paced: peak commanded speed", speed, "m/s", "<= 0.9")
    figures.record("execute --motion paced: tracking RMS", 1e3 * s["tracking_error_rms_m"], "mm",
                   "<= 5")
    figures.record("execute --motion paced: end error", 1e3 * s["end_error_m"], "mm", "<= 5")
    figures.record("execute --motion paced: lead fed forward", 1e3 * s["lead_s"], "ms", "")
    figures.record("execute --motion paced: peak torque", 100 * s["peak_torque_fraction"],
                   "% of limit", "< 100")
    assert speed > 0.5  # a fast S: a lag of one 10 ms target period would cost ≥ 5 mm
    assert 0.0 < s["lead_s"] < 0.05
    assert s["tracking_error_rms_m"] <= 0.005 and s["end_error_m"] <= 0.005
    assert s["peak_torque_fraction"] < 0.99
    # the file, read back: the arm at >= 30 Hz, the execute layout, the status with the phases
    rrd = ex / "run.rrd"
    assert_robot(rrd, float(rows[-1]["t"]) - 0.05)
    assert {(c, n) for c, n, _ in blueprint_views(rrd)} == EXECUTE_VIEWS
    _, text = values(rrd, "/status", "Text")
    doc = "".join(text)
    assert text[0].startswith("## execute") and "holding pose no" in doc
    assert all(f"**phase:** {p}" in doc for p in ("approach", "motion", "hold"))


def test_execute_motion_on_the_sim_tracks_it_and_ends_at_the_goal(demos, tmp_path, figures,
                                                                  capsys):
    import csv

    _, _, _, out = demos
    ex = tmp_path / "ex"
    goal = GOALS["longer and turned"]
    assert main(["execute", str(out), "--motion", "s", "--start", ",".join(map(str, START)),
                 "--goal", ",".join(map(str, goal)), "--out", str(ex), "--fast"]) == 0
    s = json.loads((ex / "summary.json").read_text())
    with open(ex / "robot.csv") as f:
        phases = [r["phase"] for r in csv.DictReader(f)]
    assert [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]] == [
        "approach", "motion", "hold"]
    figures.record("execute --motion tracking RMS", 1e3 * s["tracking_error_rms_m"], "mm",
                   "<= 5")
    figures.record("execute --motion end error", 1e3 * s["end_error_m"], "mm", "<= 5")
    figures.record("execute --motion peak torque", 100 * s["peak_torque_fraction"],
                   "% of limit", "< 100")
    assert s["tracking_error_rms_m"] <= 0.005 and s["end_error_m"] <= 0.005
    assert s["peak_torque_fraction"] < 0.99  # the controller clips at the limit: never there
    assert (ex / "run.rrd").stat().st_size > 0
    capsys.readouterr()
    bad = tmp_path / "bad"
    rc = main(["execute", str(out), "--motion", "zigzag", "--start", "0.35,-0.2,0.2",
               "--goal", "0.55,0.2,0.35", "--out", str(bad), "--fast"])
    _one_line(capsys, rc, "no motion 'zigzag'")
    rc = main(["execute", str(out), "--motion", "s", "--start", "0.35,-0.2,0.2",
               "--out", str(bad), "--fast"])
    _one_line(capsys, rc, "--start and --goal")
    rc = main(["execute", str(out), "--motion", "s", "--start", "0.35,-0.2,0.2",
               "--goal", "0.9,0.2,0.35", "--out", str(bad), "--fast"])
    _one_line(capsys, rc, "outside the robot's workspace")
    assert not bad.exists()
