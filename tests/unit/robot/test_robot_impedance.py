"""The impedance law on the real model: compensation, damping design, null space, rate limit."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.linalg import sqrtm

from lfd_daemon.config import RobotConfig
from lfd_daemon.robot.impedance import ImpedanceController
from lfd_daemon.robot.model import index_model, load_model

CFG = RobotConfig()


def _at_home(q_offset: np.ndarray | None = None):
    m = load_model()
    d = mujoco.MjData(m)
    idx = index_model(m)
    d.qpos[idx.arm_qpos] = np.asarray(CFG.home_q) + (0 if q_offset is None else q_offset)
    mujoco.mj_forward(m, d)
    return m, d, idx, ImpedanceController(m, d, idx, CFG)


def _pose(m, d, idx) -> tuple[np.ndarray, np.ndarray]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[idx.tcp_site])
    return d.site_xpos[idx.tcp_site].copy(), quat


def _jacobian(m, d, idx, q: np.ndarray) -> np.ndarray:
    d.qpos[idx.arm_qpos] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, idx.tcp_site)
    return np.vstack([jacp, jacr])[:, idx.arm_dof]


def test_at_the_reference_it_commands_the_compensation_and_the_velocity_feed_forward() -> None:
    """No pose or twist error while moving: what is left is the model compensation, the
    force for the TCP acceleration the joint velocities make (−Λ·J̇·q̇; J̇ by finite
    differences here) and the null-space damping."""
    m, d, idx, ctl = _at_home()
    q = d.qpos[idx.arm_qpos].copy()
    dq = np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.2, 0.1])
    h = 1e-7
    Jdot_dq = (_jacobian(m, d, idx, q + h * dq) - _jacobian(m, d, idx, q - h * dq)) / (2 * h) @ dq
    J = _jacobian(m, d, idx, q)
    d.qvel[idx.arm_dof] = dq
    mujoco.mj_forward(m, d)
    x, quat = _pose(m, d, idx)
    mujoco.mj_step1(m, d)
    ctl.compute(x, J[:3] @ dq, np.zeros(3), quat, J[3:] @ dq)
    np.testing.assert_allclose(ctl.F_ff, -ctl.Lambda @ Jdot_dq, rtol=1e-5, atol=1e-6)
    assert np.linalg.norm(ctl.F_ff[:3]) > 0.5  # it matters: newtons at these speeds
    expected = J.T @ ctl.F_ff - ctl.N @ (ctl.d_n * dq)
    ctl.tau_d[:] = expected + 0.5  # the same state again, from within the rate limit of it
    tau = ctl.compute(x, J[:3] @ dq, np.zeros(3), quat, J[3:] @ dq)
    comp = d.qfrc_bias[idx.arm_dof] + m.dof_damping[idx.arm_dof] * dq
    np.testing.assert_allclose(tau - comp, expected, atol=1e-9)


def test_holding_still_without_any_target_keeps_the_tcp_put(figures) -> None:
    m, d, idx, ctl = _at_home()
    x0, quat = _pose(m, d, idx)
    zeros = np.zeros(3)
    for _ in range(1000):
        mujoco.mj_step1(m, d)
        d.ctrl[idx.arm_ctrl] = ctl.compute(x0, zeros, zeros, quat, zeros)
        mujoco.mj_step2(m, d)
    drift = float(np.linalg.norm(d.site_xpos[idx.tcp_site] - x0))
    figures.record("hold_drift_1s", drift * 1e3, "mm", "<= 0.05")
    assert drift <= 5e-5


def test_damping_is_symmetric_positive_definite_and_null_space_is_consistent() -> None:
    m, d, idx, ctl = _at_home(np.array([0.2, 0.1, -0.3, 0.2, 0.4, -0.2, 0.1]))
    x, quat = _pose(m, d, idx)
    mujoco.mj_step1(m, d)
    ctl.compute(x, np.zeros(3), np.zeros(3), quat, np.zeros(3))
    D, Lam, N, J = ctl.D, ctl.Lambda, ctl.N, ctl.J
    np.testing.assert_allclose(D, D.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(D) > 0)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Minv = np.linalg.inv(M)[idx.arm_dof, idx.arm_dof]
    A = J @ Minv @ J.T  # away from singularities Λ is its exact inverse
    assert np.linalg.eigvalsh(A).min() > 1.0 / CFG.max_task_inertia
    np.testing.assert_allclose(np.linalg.inv(Lam), A, rtol=1e-9, atol=1e-9)
    # D = √Λ·√K + √K·√Λ (2·√(Λ·K) in 1-D, damping ratio 1)
    S, sqrtK = sqrtm(Lam).real, np.diag(np.sqrt(ctl.K))
    np.testing.assert_allclose(D, S @ sqrtK + sqrtK @ S, rtol=1e-7, atol=1e-9)
    # a null-space torque makes (almost) no task force: J̄ᵀ·N ≈ 0 with J̄ = M⁻¹JᵀΛ
    leak = Lam @ J @ Minv @ N
    assert np.abs(leak).max() < 1e-9 * np.abs(Lam @ J @ Minv).max()
    sv = np.linalg.svd(N, compute_uv=False)  # 7 joints, 6-D task: one direction is left
    assert sv[0] > 0.5 and sv[1] < 1e-9 * sv[0]


def test_torque_rate_limit_starts_from_gravity_and_allows_1_nm_per_ms() -> None:
    m, d, idx, ctl = _at_home()
    x, quat = _pose(m, d, idx)
    zeros = np.zeros(3)
    far = x + np.array([0.1, 0.0, -0.1])  # a 14 cm step: K·e asks for ~200 N at once
    taus, taus_d = [], []
    for _ in range(200):
        mujoco.mj_step1(m, d)
        tau = ctl.compute(far, zeros, zeros, quat, zeros).copy()
        comp = d.qfrc_bias[idx.arm_dof] + m.dof_damping[idx.arm_dof] * d.qvel[idx.arm_dof]
        taus.append(tau)
        taus_d.append(tau - comp)
        d.ctrl[idx.arm_ctrl] = tau
        mujoco.mj_step2(m, d)
    taus_d = np.array(taus_d)
    steps = np.abs(np.diff(np.vstack([np.zeros(7), taus_d]), axis=0))
    assert steps.max() <= 1.0 + 1e-9  # Nm per 1 ms step, from the gravity torque
    assert np.isclose(steps[:20].max(), 1.0)  # and it was needed: the limit acted
    assert np.all(np.abs(taus) <= idx.tau_max)
