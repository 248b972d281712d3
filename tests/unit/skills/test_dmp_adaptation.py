"""Rollouts to new starts, goals, goal velocities and durations; chained skills."""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import HOME, PICK, PLACE, T_BASE_CAM, pick_and_place

from lfd_daemon.skills import TaskModel, canonical_frame


@pytest.fixture(scope="module")
def task() -> TaskModel:
    model = TaskModel()
    model.absorb(pick_and_place(T_base_cam=T_BASE_CAM), T_BASE_CAM)
    return model


NEW_GOALS = [np.array([0.55, -0.25, 0.1]), np.array([0.35, 0.2, 0.05]), np.array([0.6, 0.0, 0.3])]


@pytest.mark.parametrize("name", ["reach", "position"])
def test_goal_skills_settle_at_new_goals(task, name, figures):
    skill = task.skills[name]
    rec = skill.records[0]
    worst = 0.0
    for goal in NEW_GOALS:
        ro = skill.rollout(rec.start, goal, rec.duration_s, rec.start_velocity)
        err = float(np.linalg.norm(ro.pos[-1] - goal))
        assert ro.t_s[-1] >= rec.duration_s - 1e-9
        assert ro.t_s[-1] <= rec.duration_s + 1.0 + 1e-9
        worst = max(worst, err)
    figures.record(f"{name}_goal_err_mm", worst * 1e3, "mm", "< 1")
    assert worst < 1e-3


def test_move_reaches_goal_and_final_velocity(task, figures):
    move = task.skills["move"]
    rec = move.records[0]
    worst_p, worst_v = 0.0, 0.0
    for goal in NEW_GOALS:
        for gv in (np.zeros(3), np.array([0.2, -0.1, 0.0]), np.array([0.0, 0.3, -0.2])):
            ro = move.rollout(rec.start, goal, 1.2, np.zeros(3), gv)
            assert ro.t_s[-1] == pytest.approx(1.2)
            worst_p = max(worst_p, float(np.linalg.norm(ro.pos[-1] - goal)))
            worst_v = max(worst_v, float(np.linalg.norm(ro.vel[-1] - gv)))
    figures.record("move_goal_err_mm", worst_p * 1e3, "mm", "< 1")
    figures.record("move_final_vel_err_mps", worst_v, "m/s", "< 0.01")
    assert worst_p < 1e-3
    assert worst_v < 0.01


def test_duration_change_scales_time_and_keeps_shape(task, figures):
    reach = task.skills["reach"]
    rec = reach.records[0]
    base = reach.rollout(rec.start, rec.goal, 1.0, np.zeros(3))
    slow = reach.rollout(rec.start, rec.goal, 2.0, np.zeros(3))
    s = np.linspace(0.0, 1.0, 201)
    a = np.column_stack([np.interp(s, base.t_s / 1.0, base.pos[:, d]) for d in range(3)])
    b = np.column_stack([np.interp(s, slow.t_s / 2.0, slow.pos[:, d]) for d in range(3)])
    shape_err = float(np.max(np.linalg.norm(a - b, axis=1)))
    peak_ratio = np.linalg.norm(base.vel, axis=1).max() / np.linalg.norm(slow.vel, axis=1).max()
    figures.record("shape_err_mm", shape_err * 1e3, "mm", "< 2")
    figures.record("peak_speed_ratio", peak_ratio, "", "≈ 2")
    assert shape_err < 2e-3
    assert peak_ratio == pytest.approx(2.0, rel=0.02)


def test_chained_rollouts_are_continuous(task, figures):
    """reach → move → position to a new pick and place, each from the previous end state."""
    pick, place = PICK + np.array([0.05, 0.1, 0.0]), PLACE + np.array([-0.05, 0.05, 0.02])
    reach, move, position = (task.skills[n] for n in ("reach", "move", "position"))
    r = reach.rollout(HOME, pick)
    # as `execute` does: the move goal and velocity in the demonstration's pick → place frame,
    # rotated and scaled onto the new pick → place
    m_rec, p_rec = move.records[0], position.records[0]
    demo_frame, new_frame = canonical_frame(m_rec.start, p_rec.goal), canonical_frame(pick, place)
    split = new_frame.point_from(demo_frame.point_to(m_rec.goal))
    split_v = new_frame.vector_from(demo_frame.vector_to(m_rec.goal_velocity))
    m = move.rollout(r.pos[-1], split, None, r.vel[-1], split_v)
    p = position.rollout(m.pos[-1], place, None, m.vel[-1])
    dt = 1e-3
    jumps = []
    for a, b in ((r, m), (m, p)):
        assert np.array_equal(a.pos[-1], b.pos[0]) and np.array_equal(a.vel[-1], b.vel[0])
        # no jump across the join: one step's change stays within one step's change nearby
        step_in = np.linalg.norm(b.vel[1] - b.vel[0])
        step_before = np.linalg.norm(a.vel[-1] - a.vel[-2])
        jumps.append(step_in / dt)
        figures.record("join_accel_before_mps2", step_before / dt, "m/s²")
        assert step_in <= max(3 * step_before, 5.0 * dt)  # < 5 m/s² at the join
        assert np.linalg.norm(b.pos[1] - b.pos[0]) <= np.linalg.norm(b.vel[1]) * dt + 1e-12
    figures.record("join_accel_max_mps2", max(jumps), "m/s²")
    assert np.linalg.norm(p.pos[-1] - place) < 1e-3
