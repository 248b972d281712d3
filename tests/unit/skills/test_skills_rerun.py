"""Rerun: the skills view, each demonstration beside its skill's rollout, static, in W."""

from __future__ import annotations

import numpy as np
import rerun as rr
from dmp_synth import T_BASE_CAM, pick_and_place

from lfd_daemon.logging_rerun.logger import open_recording
from lfd_daemon.skills import learn_task
from lfd_daemon.skills.rerun_log import log_skills


def test_demos_and_rollouts_are_logged_static_in_world(tmp_path):
    task, _ = learn_task(pick_and_place(T_base_cam=T_BASE_CAM), T_BASE_CAM)
    path = tmp_path / "run.rrd"
    rec = open_recording(path)
    logged = log_skills(rec, task)
    rec.flush()
    del rec
    assert sorted(logged) == sorted(n for n, s in task.skills.items() if s.count)
    view = rr.dataframe.load_recording(str(path)).view(index="time", contents="world/skills/**")
    reach = task.skills["reach"]
    r = reach.records[0]
    ro = reach.rollout(r.start, r.goal, r.duration_s, r.start_velocity,
                       r.goal_velocity if reach.variant == "goal_velocity" else None)
    demo = task.demos[0].segments["reach"]
    for entity, want in (("rollouts", ro.pos), ("demos", demo.pos)):
        col = f"/world/skills/reach/{entity}:LineStrip3D"
        table = view.select_static(col).read_all()
        strips = table.column(0).to_pylist()[0]
        assert len(strips) == len(reach.records)
        np.testing.assert_allclose(np.array(strips[0], dtype=float), want, atol=1e-6)  # float32


def test_a_long_session_draws_its_newest_rollouts_and_every_demonstration(tmp_path):
    """The view is redrawn at every release: with more demonstrations than ROLLOUTS_DRAWN,
    the rollouts are the newest ones' (its cost stays bounded) and every demonstration
    is still drawn."""
    from lfd_daemon.skills.rerun_log import ROLLOUTS_DRAWN

    segs = []
    for c in range(ROLLOUTS_DRAWN + 2):
        off = np.array([0.01 * c, -0.01 * c, 0.0])
        segs += pick_and_place(pick=np.array([0.5, 0.1, 0.05]) + off,
                               place=np.array([0.4, -0.2, 0.05]) - off, cycle=c, t0=10.0 * c,
                               T_base_cam=T_BASE_CAM)
    task, _ = learn_task(segs, T_BASE_CAM)
    path = tmp_path / "run.rrd"
    rec = open_recording(path)
    log_skills(rec, task)
    rec.flush()
    del rec
    view = rr.dataframe.load_recording(str(path)).view(index="time", contents="world/skills/**")
    reach = task.skills["reach"]
    assert reach.count == ROLLOUTS_DRAWN + 2

    def strips(entity: str) -> list:
        col = f"/world/skills/reach/{entity}:LineStrip3D"
        return view.select_static(col).read_all().column(0).to_pylist()[0]

    assert len(strips("demos")) == ROLLOUTS_DRAWN + 2
    drawn = strips("rollouts")
    assert len(drawn) == ROLLOUTS_DRAWN
    r = reach.records[-1]
    ro = reach.rollout(r.start, r.goal, r.duration_s, r.start_velocity,
                       r.goal_velocity if reach.variant == "goal_velocity" else None)
    np.testing.assert_allclose(np.array(drawn[-1], dtype=float), ro.pos, atol=1e-6)
