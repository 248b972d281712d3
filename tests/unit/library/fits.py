"""The reference the library is held to: one batch least-squares fit (also imported by the
integration tests as `unit.library.fits`)."""

from __future__ import annotations

import numpy as np

from lfd_daemon.skills import DMP_SKILLS, DmpParams
from lfd_daemon.skills._learn import to_canonical
from lfd_daemon.skills._transform import target_forces


def batch_weights(demos, variant, params: DmpParams):
    """Every demonstration's rows stacked, the ridge as extra rows, one lstsq solve."""
    rows, rhs = [], []
    for d in demos:
        _, y, yd, ydd = to_canonical(d)
        z, Phi = params.design(d.t_s / d.duration_s)
        rows.append(Phi)
        rhs.append(target_forces(variant, d.t_s, y, yd, ydd, z, params.alpha_y, params.beta_y))
    n = params.n_weights
    A = np.vstack([*rows, np.sqrt(params.ridge) * np.eye(n)])
    return np.linalg.lstsq(A, np.vstack([*rhs, np.zeros((n, 3))]), rcond=None)[0]


def worst_relative_error(task, segment_sets) -> float:
    """Largest max|w - w_batch| / max|w_batch| over the DMP skills; `segment_sets` are the
    demonstrations' {label: Demo} dicts."""
    worst = 0.0
    for label, variant in DMP_SKILLS.items():
        w = batch_weights([s[label] for s in segment_sets], variant, task.params)
        worst = max(worst, float(np.max(np.abs(task.skills[label].weights - w))
                                 / np.max(np.abs(w))))
    return worst


def held_out_rmse(skill, demo) -> float:
    """RMS distance (m) between `demo` and the skill rolled out to its start, goal, duration
    and end velocities (a demonstration the skill never saw)."""
    gv = demo.vel[-1] if skill.variant == "goal_velocity" else None
    ro = skill.rollout(demo.pos[0], demo.pos[-1], demo.duration_s, demo.vel[0], gv)
    fit = np.column_stack([np.interp(demo.t_s, ro.t_s, ro.pos[:, k]) for k in range(3)])
    return float(np.sqrt(np.mean(np.sum((fit - demo.pos) ** 2, axis=1))))
