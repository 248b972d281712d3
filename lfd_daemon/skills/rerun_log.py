"""Rerun logging of skills: `world/skills/<name>/rollout` (a line strip in W), optionally beside
the demonstration it came from (`world/skills/<name>/demo`); and the skills view, every
demonstration with its reproduction (`log_skills`)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from lfd_daemon.logging_rerun.paths import SKILLS, WORLD
from lfd_daemon.skills.task import TaskModel

ROLLOUT_COLOR = (255, 140, 0)
DEMO_COLOR = (120, 120, 255)


def rollout_path(name: str) -> str:
    return f"{WORLD}/{SKILLS}/{name}/rollout"


def demo_path(name: str) -> str:
    return f"{WORLD}/{SKILLS}/{name}/demo"


def log_rollout(
    rec: rr.RecordingStream,
    name: str,
    t: np.ndarray,
    pos: np.ndarray,
    demo_pos: np.ndarray | None = None,
) -> None:
    """Log a rollout (stamped at its first time on the `time` timeline) as one line strip."""
    rec.set_time("time", duration=float(t[0]))
    rec.log(rollout_path(name), rr.LineStrips3D([np.asarray(pos, dtype=np.float32)],
                                                colors=[ROLLOUT_COLOR], labels=[name]))
    if demo_pos is not None:
        rec.log(demo_path(name), rr.LineStrips3D(
            [np.asarray(demo_pos, dtype=np.float32)], colors=[DEMO_COLOR]))


def skills_path(name: str) -> str:
    return f"{WORLD}/{SKILLS}/{name}"


def log_skills(rec: rr.RecordingStream, task: TaskModel) -> list[str]:
    """The skills view, static: each skill's demonstrations (`.../demos`) overlaid with its
    learned rollout from each demonstration's start to its goal (`.../rollouts`), in W — the
    figures of `report`, interactive. Returns the skills logged."""
    logged = []
    for name, skill in task.skills.items():
        demos, rollouts, labels = [], [], []
        for r in skill.records:
            demo = next((d.segments[name] for d in task.demos
                         if d.index == r.demo and name in d.segments), None)
            gv = r.goal_velocity if skill.variant == "goal_velocity" else None
            ro = skill.rollout(r.start, r.goal, r.duration_s, r.start_velocity, gv)
            rollouts.append(np.asarray(ro.pos, dtype=np.float32))
            labels.append(f"{name} demo {r.demo}")
            if demo is not None:
                demos.append(np.asarray(demo.pos, dtype=np.float32))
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
