"""Rerun: a rollout at `world/skills/<name>/rollout`, beside the demonstration it came from."""

from __future__ import annotations

import numpy as np
import rerun as rr
from dmp_synth import HOME, PICK, T_BASE_CAM, pick_and_place

from lfd_daemon.logging_rerun.logger import open_recording
from lfd_daemon.skills import learn_task
from lfd_daemon.skills.rerun_log import log_rollout


def test_rollout_and_demo_are_logged_in_world(tmp_path):
    task, _ = learn_task(pick_and_place(T_base_cam=T_BASE_CAM), T_BASE_CAM)
    reach = task.skills["reach"]
    ro = reach.rollout(HOME, PICK + 0.05)
    demo = task.demos[0].segments["reach"]
    path = tmp_path / "run.rrd"
    rec = open_recording(path)
    log_rollout(rec, "reach", ro.t_s + 4.0, ro.pos, demo.pos)
    rec.flush()
    del rec

    table = rr.dataframe.load_recording(str(path)).view(
        index="time", contents="world/skills/**").select().read_all()
    strips = {}
    for entity in ("rollout", "demo"):
        col = f"/world/skills/reach/{entity}:LineStrip3D"
        assert col in table.column_names
        strips[entity] = np.array(table.column(col)[0].as_py()[0], dtype=float)
    assert table.column("time")[0].value == 4_000_000_000  # ns on the run clock
    np.testing.assert_allclose(strips["rollout"], ro.pos, atol=1e-6)  # float32
    np.testing.assert_allclose(strips["demo"], demo.pos, atol=1e-6)
