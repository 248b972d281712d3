"""Against movement_primitives in DESIGN.md's reference configurations.

Both learners get identical samples of a demonstration that starts and ends at rest, at the
1 kHz rollout rate; as the Segment's velocity ours gets the estimate movement_primitives
itself derives for that class (central differences for DMP, backward differences with v0 = 0
for DMPWithFinalVelocity), so the two learn from the same data. Rollouts are compared sample
by sample on movement_primitives' own time grid.
"""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import rest_to_rest, rms

from lfd_daemon.messages import Segment
from lfd_daemon.skills import DmpParams, Skill, demo_from_segment

mp_dmp = pytest.importorskip("movement_primitives.dmp")

CASES = [(1.0, 50), (1.5, 30)]  # duration (s), weights per dimension
START = np.array([0.3, -0.1, 0.2])
GOAL = np.array([0.6, 0.15, 0.1])


def _demo(tau: float) -> tuple[np.ndarray, np.ndarray]:
    t, pos, _ = rest_to_rest(START, GOAL, tau, int(round(tau * 1000)) + 1,
                             lateral=np.array([0.0, 0.05, 0.08]))
    return t, pos


def _ours(variant: str, t: np.ndarray, pos: np.ndarray, vel: np.ndarray, n_weights: int):
    params = DmpParams(n_weights=n_weights, n_samples=len(t))
    demo = demo_from_segment(Segment("move", 0.0, t[-1], 0, t, pos, vel), np.eye(4), len(t))
    assert np.array_equal(demo.pos, pos)  # the resampling is the identity on this grid
    skill = Skill("s", variant, params)
    skill.absorb(demo, 0)
    gv = demo.vel[-1] if variant == "goal_velocity" else None
    return skill.rollout(pos[0], pos[-1], float(t[-1]), demo.vel[0], gv)


def _at(t_demo: np.ndarray, t: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t_demo, t, pos[:, d]) for d in range(3)])


@pytest.mark.parametrize(("tau", "n_weights"), CASES)
def test_plain_dmp_matches_movement_primitives(tau, n_weights, figures):
    t, pos = _demo(tau)
    ours = _ours("goal", t, pos, np.gradient(pos, t, axis=0), n_weights)
    ref = mp_dmp.DMP(n_dims=3, execution_time=tau, dt=0.001, int_dt=0.001, smooth_scaling=True,
                     alpha_y=25.0, beta_y=6.25, n_weights_per_dim=n_weights)
    ref.imitate(t, pos)
    t_ref, y_ref = ref.open_loop(step_function="euler")
    n = len(t_ref)
    np.testing.assert_allclose(ours.t_s[:n], t_ref, atol=1e-12)
    agree = rms(ours.pos[:n], y_ref)
    err_ours = rms(_at(t, ours.t_s, ours.pos), pos)
    err_ref = rms(_at(t, t_ref, y_ref), pos)
    figures.record(f"agree_T{tau}_mm", agree * 1e3, "mm", "<= 0.1")
    figures.record(f"repro_ours_T{tau}_mm", err_ours * 1e3, "mm", "<= mp's")
    figures.record(f"repro_mp_T{tau}_mm", err_ref * 1e3, "mm")
    assert agree <= 1e-4
    # Same equations on the same data, so the two errors are equal up to the least-squares
    # solve: ours adds the configured ridge (1e-6) to a solve, mp's pinv has none. That moves the
    # figure in its fourth digit (2e-4 relative here; 3e-5 with ridge 0), either way.
    figures.record(f"repro_ours_over_mp_T{tau}", err_ours / err_ref, "", "<= 1 + 1e-3")
    assert err_ours <= err_ref * (1 + 1e-3)


@pytest.mark.parametrize(("tau", "n_weights"), CASES)
def test_final_velocity_dmp_matches_movement_primitives(tau, n_weights, figures):
    t, pos = _demo(tau)
    vel = np.zeros_like(pos)
    vel[1:] = np.diff(pos, axis=0) / np.diff(t)[:, None]
    ours = _ours("goal_velocity", t, pos, vel, n_weights)
    ref = mp_dmp.DMPWithFinalVelocity(n_dims=3, execution_time=tau, dt=0.001,
                                      n_weights_per_dim=n_weights)
    ref.imitate(t, pos)
    t_ref, y_ref = ref.open_loop()
    n = len(t_ref)
    assert len(ours.t_s) == n
    np.testing.assert_allclose(ours.t_s, t_ref, atol=1e-12)
    agree = rms(ours.pos, y_ref)
    err_ours = rms(_at(t, ours.t_s, ours.pos), pos)
    err_ref = rms(_at(t, t_ref, y_ref), pos)
    figures.record(f"agree_T{tau}_mm", agree * 1e3, "mm", "<= 0.1")
    figures.record(f"repro_ours_T{tau}_mm", err_ours * 1e3, "mm", "<= mp's")
    figures.record(f"repro_mp_T{tau}_mm", err_ref * 1e3, "mm")
    assert agree <= 1e-4
    assert err_ours <= err_ref
