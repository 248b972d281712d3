"""The quaternion DMP against movement_primitives' `CartesianDMP` (its orientation part) in
the reference configurations, a new goal orientation, and incremental = batch learning.

As the position reference tests: a demonstration from rest to rest sampled at the 1 kHz
rollout rate; ours is fed the angular velocity and acceleration movement_primitives derives
itself (pytransform3d's quaternion gradient, the final velocity and acceleration zeroed), so
both learn from the same samples; rollouts are compared sample by sample on its time grid.
"""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import profile

from lfd_daemon import quaternion as qt
from lfd_daemon.skills import DmpParams
from lfd_daemon.skills.orientation import (
    DOWN,
    OrientationDemo,
    OrientationDmp,
    angular_velocity,
    demo_statistics,
    orientation_demo,
    target_forces,
    with_yaw,
    yaw,
    yaw_frame,
)

mp_dmp = pytest.importorskip("movement_primitives.dmp")
pr = pytest.importorskip("pytransform3d.rotations")

CASES = [(1.0, 50), (1.5, 30)]  # duration (s), weights per dimension
Q_START = qt.exp(np.array([0.2, -0.4, 0.3]))
TURN = np.array([0.3, 0.5, -0.9])  # the demonstration's start → goal rotation (rad)
BUMP = np.array([0.35, -0.2, 0.1])  # a sideways excursion on the way, back by the end


def turning(q_start: np.ndarray, turn: np.ndarray, tau: float, n: int,
            bump: np.ndarray = BUMP) -> tuple[np.ndarray, np.ndarray]:
    """t, q of a rest-to-rest turn by `turn` with a bump, in the base frame."""
    t = np.linspace(0.0, tau, n)
    mj, _, b, _ = profile(t / tau)
    return t, qt.continuous(qt.mul(qt.exp(np.outer(mj, turn) + np.outer(b, bump)), q_start))


def _mp_derivatives(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dt = np.gradient(t)
    w = pr.quaternion_gradient(q) / dt[:, None]
    w[-1] = 0.0
    a = np.gradient(w, axis=0) / dt[:, None]
    a[-1] = 0.0
    return w, a


def _deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(qt.angle(a, b))


@pytest.mark.parametrize(("tau", "n_weights"), CASES)
def test_matches_movement_primitives_cartesian_dmp(tau, n_weights, figures):
    t, q = turning(Q_START, TURN, tau, int(round(tau * 1000)) + 1)
    w, a = _mp_derivatives(t, q)
    params = DmpParams(n_weights=n_weights, n_samples=len(t))
    ours = OrientationDmp(params)
    ours.absorb(OrientationDemo(t, q, w, a))
    mine = ours.rollout(q[0], q[-1], tau)
    ref = mp_dmp.CartesianDMP(execution_time=tau, dt=0.001, int_dt=0.001, smooth_scaling=True,
                              alpha_y=25.0, beta_y=6.25, n_weights_per_dim=n_weights)
    ref.imitate(t, np.hstack([np.zeros((len(t), 3)), q]))
    t_ref, y_ref = ref.open_loop(quaternion_step_function="python")
    n = len(t_ref)
    np.testing.assert_allclose(mine.t_s[:n], t_ref, atol=1e-12)
    agree = _deg(mine.quat[:n], y_ref[:, 3:]).max()
    repro_ours = np.sqrt(np.mean(_deg(mine.quat[: len(t)], q) ** 2))
    repro_mp = np.sqrt(np.mean(_deg(y_ref[: len(t), 3:], q) ** 2))
    figures.record(f"quat agree T{tau} max", agree, "deg", "<= 0.1")
    figures.record(f"quat repro ours T{tau}", repro_ours, "deg RMS", "<= mp's")
    figures.record(f"quat repro mp T{tau}", repro_mp, "deg RMS")
    assert agree <= 0.1
    # same equations on the same data: ours adds the configured ridge (1e-6) to the solve
    assert repro_ours <= repro_mp * (1 + 1e-3)


def test_a_new_goal_orientation_is_reached(figures):
    """Measured as DESIGN.md measures reach/position goals: at the rollout's last sample, T +
    1 s (the spring still closes the gap to a goal the demonstration did not have at T)."""
    tau = 1.2
    t, q = turning(Q_START, TURN, tau, 200)
    dmp = OrientationDmp(DmpParams())
    dmp.absorb(orientation_demo(t, q, DmpParams().n_samples))
    worst_T, worst_settled = 0.0, 0.0
    rng = np.random.default_rng(4)
    for _ in range(5):
        start = qt.mul(qt.exp(rng.normal(0.0, 0.5, 3)), Q_START)
        goal = qt.mul(qt.exp(rng.normal(0.0, 0.6, 3)), start)
        out = dmp.rollout(start, goal, tau, run_s=tau + 1.0)
        at_T = int(round(tau / DmpParams().dt_s))
        worst_T = max(worst_T, float(_deg(out.quat[at_T], goal)))
        worst_settled = max(worst_settled, float(_deg(out.quat[-1], goal)))
        assert _deg(out.quat[0], start) < 1e-9
    figures.record("new goal error at T (worst of 5)", worst_T, "deg")
    figures.record("new goal error at T + 1 s (worst of 5)", worst_settled, "deg", "<= 0.5")
    assert worst_settled <= 0.5
    assert worst_T < 10  # on its way at T already


def test_the_learned_turn_is_carried_into_a_new_start_yaw():
    """A demonstration from a start turned about the vertical, the same turn in its own yaw
    frame, gives the same statistics: what is learned is the change relative to the start's
    heading (a turn about the vertical stays one, and a tilt stays a tilt)."""
    tau, params = 1.0, DmpParams()
    for heading in (1.9, -2.6):
        turn_z = qt.exp(np.array([0.0, 0.0, heading]))
        other = qt.mul(turn_z, Q_START)
        R = qt.to_matrix(turn_z)  # maps the first start onto the other
        t, q1 = turning(Q_START, TURN, tau, 150)
        _, q2 = turning(other, R @ TURN, tau, 150, R @ BUMP)
        assert abs(np.angle(np.exp(1j * (yaw(other) - yaw(Q_START) - heading)))) < 1e-9
        s1 = demo_statistics(orientation_demo(t, q1, params.n_samples), params)
        s2 = demo_statistics(orientation_demo(t, q2, params.n_samples), params)
        assert np.allclose(s1[1], s2[1], rtol=0, atol=1e-9 * np.abs(s1[1]).max())
        dmp = OrientationDmp(params)
        dmp.absorb(orientation_demo(t, q1, params.n_samples))
        out = dmp.rollout(q2[0], q2[-1], tau)
        idx = np.round(t / params.dt_s).astype(int)
        assert _deg(out.quat[idx], q2).max() < 1.0


def test_yaw_is_the_heading_against_gripper_down():
    for psi in (-3.0, -1.2, 0.0, 0.4, 2.9):
        q = with_yaw(psi)
        assert abs(float(yaw(q)) - psi) < 1e-9
        assert abs(float(yaw(-q)) - psi) < 1e-9  # either sign
        tilted = qt.mul(q, qt.exp(np.array([0.3, -0.2, 0.0])))  # tilted in its own frame
        assert abs(float(yaw(tilted)) - psi) < 0.05
    assert np.allclose(with_yaw(0.0), DOWN)


def test_incremental_equals_batch(figures):
    params = DmpParams()
    rng = np.random.default_rng(9)
    dmp = OrientationDmp(params)
    Phis, Fs = [], []
    for k in range(4):
        start = qt.exp(rng.normal(0.0, 1.0, 3))
        tau = float(rng.uniform(0.8, 1.6))
        t, q = turning(start, TURN + rng.normal(0.0, 0.2, 3), tau, int(rng.integers(40, 90)),
                       BUMP + rng.normal(0.0, 0.1, 3))
        demo = orientation_demo(t, q, params.n_samples)
        dmp.absorb(demo)
        z, Phi = params.design(demo.t_s / demo.duration_s)
        Phis.append(Phi)
        Fs.append(target_forces(demo, z, params.alpha_y, params.beta_y)
                  @ yaw_frame(demo.quat[0]))
        Phi_all, F_all = np.vstack(Phis), np.vstack(Fs)
        batch = np.linalg.solve(Phi_all.T @ Phi_all + params.ridge * np.eye(params.n_weights),
                                Phi_all.T @ F_all)
        rel = np.abs(dmp.weights - batch).max() / np.abs(batch).max()
        assert rel <= 1e-9, k
    assert dmp.stats.count == 4
    figures.record("quat incremental vs batch (4 demos)", rel, "relative", "<= 1e-9")


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """SO(3)'s left Jacobian: d/dt exp(r) = [J_l(r) r'] × exp(r)."""
    th = np.linalg.norm(r)
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.eye(3) + (1 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * K @ K


def test_resampling_and_angular_velocity():
    tau = 1.0
    t, q = turning(Q_START, TURN, tau, 2001)
    w = angular_velocity(t, q)
    mj, mjd, b, bd = profile(t / tau)
    r = np.outer(mj, TURN) + np.outer(b, BUMP)
    rd = (np.outer(mjd, TURN) + np.outer(bd, BUMP)) / tau
    exact = np.array([_left_jacobian(ri) @ rdi if np.linalg.norm(ri) > 0 else rdi
                      for ri, rdi in zip(r, rd, strict=True)])
    assert np.abs(w[1:-1] - exact[1:-1]).max() < 1e-5
    coarse = orientation_demo(t[::40], q[::40] * -1.0, 200)  # sign-flipped input
    assert len(coarse.t_s) == 200 and coarse.t_s[0] == 0.0
    fine = np.interp(coarse.t_s, t, np.arange(len(t))).round().astype(int)
    assert _deg(coarse.quat, q[fine]).max() < 0.2
    assert np.all(np.sum(coarse.quat[1:] * coarse.quat[:-1], axis=1) > 0)
    assert np.abs(coarse.angvel - exact[fine]).max() < 0.05
