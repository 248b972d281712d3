"""The reproduction plan of `execute`: skills chained without jumps onto a new pick and place."""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import HOME, PICK, PLACE, pick_and_place

from lfd_daemon.errors import InputError
from lfd_daemon.execution.plan import PlanConfig, move_goal, plan_task
from lfd_daemon.skills import TaskModel, learn_task


@pytest.fixture(scope="module")
def task() -> TaskModel:
    segs = pick_and_place() + pick_and_place(HOME + [0.05, 0.1, 0.0], PICK + [0.05, 0.05, 0.0],
                                             PLACE + [-0.05, 0.0, 0.0], cycle=1, t0=10.0)
    task, _ = learn_task(segs, np.eye(4))
    return task


def test_plan_visits_pick_and_place_in_mtm_order(task, figures):
    pick, place = np.array([0.55, -0.1, 0.03]), np.array([0.4, 0.25, 0.06])
    start = np.array([0.35, 0.0, 0.4])
    plan = plan_task(task, start, pick, place, PlanConfig(rate_hz=100.0))
    change = np.flatnonzero(plan.phase[1:] != plan.phase[:-1]) + 1
    labels = [plan.phase[0], *plan.phase[change]]
    assert labels == ["reach", "grasp", "move", "position", "release"]
    assert np.all(np.diff(plan.t) > 0) and np.allclose(np.diff(plan.t), 0.01, atol=1e-6)
    grasp = plan.phase == "grasp"
    release = plan.phase == "release"
    assert np.all(plan.pos[grasp] == pick) and np.all(plan.pos[release] == place)
    # the skills themselves end where the gripper acts: reach at pick, position at place
    err_pick = np.linalg.norm(plan.pos[np.flatnonzero(plan.phase == "reach")[-1]] - pick)
    err_place = np.linalg.norm(plan.pos[np.flatnonzero(plan.phase == "position")[-1]] - place)
    figures.record("plan pick error", err_pick * 1e3, "mm", "< 1")
    figures.record("plan place error", err_place * 1e3, "mm", "< 1")
    assert err_pick < 1e-3 and err_place < 1e-3
    assert np.all(plan.width[grasp] == 0.0) and np.all(plan.width[release] == 0.08)
    # continuity at every join: no position jump larger than one step at the peak speed
    step = np.linalg.norm(np.diff(plan.pos, axis=0), axis=1)
    assert step.max() < 0.01 * np.linalg.norm(plan.vel, axis=1).max() * 1.5 + 1e-6


def test_move_goal_follows_the_new_pick_to_place(task):
    g, gv = move_goal(task, PICK, PLACE)
    # on the demonstrated pick and place, the move ends between them, above the line
    d = PLACE - PICK
    s = (g - PICK) @ d / (d @ d)
    assert 0.4 < s < 0.9 and g[2] > PICK[2]
    assert gv @ d > 0  # still moving towards the place
    # a pick→place twice as long, turned by 90°: the goal turns and scales with it
    pick2 = PICK
    place2 = PICK + 2.0 * np.array([-d[1], d[0], d[2]])
    g2, gv2 = move_goal(task, pick2, place2)
    assert np.linalg.norm(g2 - pick2) == pytest.approx(2 * np.linalg.norm(g - PICK), rel=0.05)
    assert np.linalg.norm(gv2) == pytest.approx(2 * np.linalg.norm(gv), rel=0.05)


def test_missing_skill_is_an_input_error():
    with pytest.raises(InputError, match="reach"):
        plan_task(TaskModel(), HOME, PICK, PLACE)
