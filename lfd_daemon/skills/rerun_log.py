"""Rerun logging of skills: `world/skills/<name>/rollout` (a line strip in W), optionally beside
the demonstration it came from (`world/skills/<name>/demo`)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from lfd_daemon.logging_rerun.paths import SKILLS, WORLD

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
