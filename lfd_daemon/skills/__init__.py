"""Skills: Dynamic Movement Primitives learned incrementally from demonstrations.

Notation, shared by every module here. Per dimension of W (X, Y, Z, one phase for all):
tau the duration (s); s = t / tau normalised time; z = exp(-alpha_z s) the phase;
y, y', y'' position, velocity, acceleration; y0 the start, g the goal, g' the goal velocity;
f(z) = z * sum_i w_i psi_i(z) / sum_i psi_i(z) the forcing term with Gaussians psi_i evenly
spaced in time; alpha_y, beta_y the transformation system's gains (K = alpha beta, D = alpha).
Learning runs forces -> design matrix -> ridge regression on sufficient statistics in each
demonstration's canonical frame; see `_learn`, `_transform`, `_frame`, `_integrate`.
"""

from lfd_daemon.skills._frame import CanonicalFrame, canonical_frame
from lfd_daemon.skills._learn import DmpParams, Statistics, demo_statistics, ridge_weights
from lfd_daemon.skills._resample import Demo, SegmentRejected, demo_from_segment
from lfd_daemon.skills._transform import VARIANTS, Variant
from lfd_daemon.skills.skill import DemoRecord, Rollout, Skill
from lfd_daemon.skills.store import load_task, save_task
from lfd_daemon.skills.task import DMP_SKILLS, Demonstration, TaskModel, learn_task

__all__ = [
    "DMP_SKILLS",
    "VARIANTS",
    "CanonicalFrame",
    "Demo",
    "DemoRecord",
    "Demonstration",
    "DmpParams",
    "Rollout",
    "SegmentRejected",
    "Skill",
    "Statistics",
    "TaskModel",
    "Variant",
    "canonical_frame",
    "demo_from_segment",
    "demo_statistics",
    "learn_task",
    "load_task",
    "ridge_weights",
    "save_task",
]
