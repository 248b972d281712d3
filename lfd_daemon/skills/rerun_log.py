"""Rerun logging of skills: the skills view, every demonstration with its reproduction
(`log_skills`), shared by the sessions (after each learned demonstration) and `execute`."""

from __future__ import annotations

import numpy as np
import rerun as rr

from lfd_daemon.logging_rerun.paths import SKILLS, WORLD
from lfd_daemon.skills.task import TaskModel

ROLLOUT_COLOR = (255, 140, 0)
# rollouts drawn per skill, the newest demonstrations': each is a DMP integration (~4 ms),
# all redone at every release, so drawing every one grew a 20-cycle session's release to
# 235 ms on the live loop; the demonstrations themselves are all drawn
ROLLOUTS_DRAWN = 6
DEMO_COLOR = (120, 120, 255)


def skills_path(name: str) -> str:
    return f"{WORLD}/{SKILLS}/{name}"


def log_skills(rec: rr.RecordingStream, task: TaskModel) -> list[str]:
    """The skills view, static: each skill's demonstrations (`.../demos`) overlaid with its
    learned rollout from the start to the goal of each of its newest `ROLLOUTS_DRAWN`
    demonstrations (`.../rollouts`), in W — the figures of `report`, interactive. Returns
    the skills logged."""
    logged = []
    for name, skill in task.skills.items():
        demos, rollouts, labels = [], [], []
        for k, r in enumerate(skill.records):
            demo = next((d.segments[name] for d in task.demos
                         if d.index == r.demo and name in d.segments), None)
            if demo is not None:
                demos.append(np.asarray(demo.pos, dtype=np.float32))
            if k < len(skill.records) - ROLLOUTS_DRAWN:
                continue
            gv = r.goal_velocity if skill.variant == "goal_velocity" else None
            ro = skill.rollout(r.start, r.goal, r.duration_s, r.start_velocity, gv)
            rollouts.append(np.asarray(ro.pos, dtype=np.float32))
            labels.append(f"{name} demo {r.demo}")
        if not rollouts:
            continue
        base = skills_path(name)
        rec.log(f"{base}/rollouts", rr.LineStrips3D(rollouts, colors=[ROLLOUT_COLOR],
                                                    radii=0.003, labels=labels,
                                                    show_labels=False), static=True)
        if demos:
            rec.log(f"{base}/demos", rr.LineStrips3D(demos, colors=[DEMO_COLOR], radii=0.002),
                    static=True)
        logged.append(name)
    return logged
