"""Skills with orientation: the quaternion DMP beside the position DMP of each skill, learned
from segments in C incrementally (= batch), stored in skills.json, and the session's lookup
that attaches the hand orientation to the segmenter's segments."""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import HOME, PICK, PLACE, T_BASE_CAM, pick_and_place, profile, turning

from lfd_daemon import quaternion as qt
from lfd_daemon.execution.plan import PlanConfig, nearest_turn, plan_task
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import Segment
from lfd_daemon.session.learn import OrientationHistory
from lfd_daemon.skills import TaskModel, demo_from_segment, learn_task, load_task, save_task
from lfd_daemon.skills.orientation import orientation_demo, target_forces, with_yaw, yaw, yaw_frame


def _yaw_path(k: int):
    """Yaw (rad) over a cycle's time: a different turn per demonstration."""
    def f(t: np.ndarray) -> np.ndarray:
        reach = profile(np.clip(t, 0.0, 1.0))[0]
        carry = profile(np.clip((t - 1.3) / 1.4, 0.0, 1.0))[0]
        return 0.2 * k + (0.3 - 0.05 * k) * reach + (-0.4 + 0.1 * k) * carry
    return f


def _cycles(n: int) -> list[Segment]:
    segs = []
    for k in range(n):
        one = pick_and_place(HOME + [0.02 * k, 0.03 * k, 0.0], PICK + [0.03 * k, 0.0, 0.0],
                             PLACE - [0.0, 0.02 * k, 0.0], cycle=k, T_base_cam=T_BASE_CAM)
        segs += turning(one, _yaw_path(k), np.radians(5.0 + 3 * k), T_BASE_CAM)
    return segs


def test_a_segment_orientation_goes_into_w_on_the_skill_grid():
    seg = next(s for s in _cycles(1) if s.label == "move")
    demo = demo_from_segment(seg, T_BASE_CAM, 200)
    assert demo.quat is not None and demo.quat.shape == (200, 4)
    # its start and end, in W: the hand's yaw there (the tilt bump is back to 0 at the ends)
    path = _yaw_path(0)
    assert float(yaw(demo.quat[0])) == pytest.approx(float(path(seg.t_s[0])), abs=1e-9)
    assert float(yaw(demo.quat[-1])) == pytest.approx(float(path(seg.t_s[-1])), abs=1e-9)
    assert float(yaw(demo.quat[0])) - float(yaw(demo.quat[-1])) > 0.1  # it turned
    # the angular velocity into W with it: the rate of the yaw about base z
    mid = 100
    dt = demo.t_s[1] - demo.t_s[0]
    rate = (float(yaw(demo.quat[mid + 1])) - float(yaw(demo.quat[mid - 1]))) / (2 * dt)
    assert demo.angvel[mid, 2] == pytest.approx(rate, rel=0.05)
    # no orientation: a constant one (identity, at rest), which adds no orientation forces
    bare = demo_from_segment(Segment("move", seg.t_start, seg.t_end, 0, seg.t_s, seg.pos,
                                     seg.vel), T_BASE_CAM, 200)
    q, w = bare.orientation()
    assert bare.quat is None and np.all(q == [1, 0, 0, 0]) and not w.any()


def test_untracked_orientation_rows_are_held_from_the_nearest_tracked_one():
    seg = next(s for s in _cycles(1) if s.label == "reach")
    quat = seg.quat.copy()
    quat[:10] = np.nan
    quat[40:45] = np.nan
    demo = demo_from_segment(Segment(seg.label, seg.t_start, seg.t_end, 0, seg.t_s, seg.pos,
                                     seg.vel, quat=quat, angvel=seg.angvel), T_BASE_CAM, 101)
    full = demo_from_segment(seg, T_BASE_CAM, 101)
    assert np.all(np.isfinite(demo.quat))
    assert qt.angle(demo.quat[0], full.quat[10]) < 1e-9  # held from the first tracked row
    assert np.degrees(qt.angle(demo.quat, full.quat)).max() < 2.0


def test_orientation_incremental_equals_batch(figures):
    """Each skill's orientation weights after absorbing demonstrations one at a time equal a
    single least-squares fit on all of them stacked (forces in each start's yaw frame)."""
    segs = _cycles(4)
    task = TaskModel()
    Phis: dict[str, list] = {}
    Fs: dict[str, list] = {}
    worst = 0.0
    for k in range(4):
        task.absorb([s for s in segs if s.cycle == k], T_BASE_CAM)
        for name, sk in task.skills.items():
            seg = next(s for s in segs if s.cycle == k and s.label == name)
            demo = demo_from_segment(seg, T_BASE_CAM, task.params.n_samples)
            od = orientation_demo(demo.t_s, demo.quat, len(demo.t_s), demo.angvel)
            z, Phi = task.params.design(od.t_s / od.duration_s)
            F = target_forces(od, z, task.params.alpha_y, task.params.beta_y)
            Phis.setdefault(name, []).append(Phi)
            Fs.setdefault(name, []).append(F @ yaw_frame(od.quat[0]))
            P, F_all = np.vstack(Phis[name]), np.vstack(Fs[name])
            batch = np.linalg.solve(P.T @ P + task.params.ridge * np.eye(task.params.n_weights),
                                    P.T @ F_all)
            rel = np.abs(sk.orientation.weights - batch).max() / np.abs(batch).max()
            worst = max(worst, rel)
            assert sk.orientation.stats.count == sk.count == k + 1
    figures.record("skill orientation incremental vs batch (4 demos, 3 skills)", worst,
                   "relative", "<= 1e-9")
    assert worst <= 1e-9


def test_a_learned_skill_reproduces_its_demonstrated_turn(figures):
    task, _ = learn_task(_cycles(1), T_BASE_CAM)
    worst = 0.0
    for name in ("reach", "move", "position"):
        sk = task.skills[name]
        demo = task.demos[0].segments[name]
        r = sk.records[0]
        gv = r.goal_velocity if sk.variant == "goal_velocity" else None
        ro = sk.rollout(r.start, r.goal, r.duration_s, r.start_velocity, gv, r.start_quat,
                        r.goal_quat)
        i = np.round(demo.t_s / (ro.t_s[1] - ro.t_s[0])).astype(int)
        i = np.minimum(i, len(ro.t_s) - 1)
        worst = max(worst, float(np.degrees(qt.angle(ro.quat[i], demo.quat)).max()))
    figures.record("orientation reproduction, worst sample (3 skills)", worst, "deg", "<= 1")
    assert worst <= 1.0


def test_orientation_round_trips_through_skills_json(tmp_path):
    task, _ = learn_task(_cycles(2), T_BASE_CAM)
    save_task(task, tmp_path / "skills.json")
    back = load_task(tmp_path / "skills.json")
    for name, sk in task.skills.items():
        assert np.array_equal(back.skills[name].orientation.weights, sk.orientation.weights)
        assert all(np.array_equal(a.start_quat, b.start_quat) and np.array_equal(
            a.goal_quat, b.goal_quat) for a, b in zip(back.skills[name].records, sk.records,
                                                       strict=True))
        assert back.skills[name].yaw_change() == sk.yaw_change()
    d0 = back.demos[0].segments["move"]
    assert np.array_equal(d0.quat, task.demos[0].segments["move"].quat)


def test_the_session_attaches_the_orientation_at_the_segment_times():
    hist = OrientationHistory()
    t = np.arange(0.0, 3.0, 1 / 30)
    q = with_yaw(0.5 * t)
    for ti, qi in zip(t, q, strict=True):
        valid = not 1.0 <= ti < 1.2
        hist.add(float(ti), RotationOutput(qi if valid else np.full(4, np.nan),
                                           np.array([0.0, 0.0, 0.5]) if valid
                                           else np.full(3, np.nan), valid, False, valid))
    seg = Segment("move", t[15], t[60], 0, t[15:61], np.zeros((46, 3)), np.zeros((46, 3)))
    out = hist.attach(seg)
    assert np.array_equal(out.quat[:10], q[15:25])
    assert np.isnan(out.quat[(t[15:61] >= 1.0) & (t[15:61] < 1.2)]).all()
    hist.drop_before(float(t[60]))
    assert hist.t[0] == pytest.approx(t[60])
    # a time that is no frame's: no orientation there rather than a neighbour's
    off = hist.attach(Segment("move", 2.0, 2.1, 0, np.array([t[60] + 0.01, t[61]]),
                              np.zeros((2, 3)), np.zeros((2, 3))))
    assert np.isnan(off.quat[0]).all() and np.array_equal(off.quat[1], q[61])


def test_the_plan_turns_to_the_pick_and_place_yaws_mod_180():
    task, _ = learn_task(_cycles(1), T_BASE_CAM)
    turn = task.skills["move"].yaw_change() + task.skills["position"].yaw_change()
    assert turn == pytest.approx(-0.4, abs=1e-6)
    cfg = PlanConfig(max_angular_speed_radps=0.8)
    for pick_deg, place_deg in ((30.0, -45.0), (-100.0, 60.0), (170.0, None)):
        pick_rad = np.radians(pick_deg)
        plan = plan_task(task, HOME, PICK, PLACE, cfg, 0.0, pick_rad,
                         None if place_deg is None else np.radians(place_deg))
        grasp, release = plan.phase == "grasp", plan.phase == "release"
        at_pick = plan.yaw[grasp][0]
        assert abs(at_pick) <= np.pi / 2 + 1e-9  # the nearer of yaw and yaw + 180°
        assert abs(np.remainder(at_pick - pick_rad + np.pi / 2, np.pi) - np.pi / 2) < 1e-9
        want = pick_rad + turn if place_deg is None else np.radians(place_deg)
        at_place = plan.yaw[release][0]
        assert abs(np.remainder(at_place - want + np.pi / 2, np.pi) - np.pi / 2) < 1e-9
        assert np.all(plan.yaw[grasp] == at_pick) and np.all(plan.yaw[release] == at_place)
        rate = np.abs(np.diff(plan.yaw) / np.diff(plan.t))
        assert rate.max() <= 0.8 * 1.05  # slowed to the angular speed limit where needed
    assert nearest_turn(np.radians(170.0), 0.0) == pytest.approx(np.radians(-10.0))
