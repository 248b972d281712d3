"""Cartesian impedance control of the Panda's TCP (position and orientation), in torque.

    e     = sat(x_ref − x, rotvec(q_ref ⊗ q⁻¹))    ė = (ẋ_ref, ω_ref) − J·q̇
    F     = K·e + D·ė + sat(Λ_ff·(a_ref − J̇·q̇))
    Λ     = V·diag(λᵢ)·Vᵀ,  λᵢ = 1/max(wᵢ, 1/Λ_max)   J·M⁻¹·Jᵀ = V·diag(w)·Vᵀ
    D     = S·√K + √K·S,  S = V·diag(√min(λᵢ, λ_s))·Vᵀ   damping ratio 1 (Albu-Schäffer et
                                                       al., ICRA 2003); 2·√(ΛK) in 1-D
    N     = I − Jᵀ·Λ·J·M⁻¹                            dynamically consistent null space
    τ_d   = Jᵀ·F + N·(k_n·(q_home − q) − d_n·q̇) + τ_limits
    τ     = clip(rate_limit(τ_d) + qfrc_bias + b·q̇)

Model compensation: a real Panda takes torque commands "without gravity and friction"
(libfranka's `franka::Torques`), its firmware adds both. Here qfrc_bias (gravity, Coriolis)
and b·q̇, the model's viscous joint damping (1 Nm·s/rad: several N at the TCP at 0.5 m/s if
left to the impedance), play that part; an unmodelled payload or push stays unknown.
The rate limit (1 Nm per ms) acts on τ_d, the torque without the compensation, as in
franka_ros' example controllers; it starts from zero, i.e. from the gravity torque.

Feed-forward: Λ·(a_ref − J̇·q̇) is the force for the reference's acceleration less the TCP
acceleration the joint velocities make by themselves (a straight line at 0.5 m/s swings
joint 1, which alone pulls the TCP ~4 mm inwards); without it a path lags by Λ·a/K.

Near singularities (an unreachable reference stretches the arm): Λ's eigenvalues are capped
at Λ_max instead of damping every direction ((J·M⁻¹·Jᵀ + ε·I)⁻¹), which keeps Λ and N exact
elsewhere, so the posture torque does not leak into the task. Along directions heavier than
λ_s the damping uses λ_s and the feed-forward fades out (gone at 2·λ_s): there J̇·q̇ grows
with q̇² and the capped Λ is no model of the arm, so both would feed the motion they
measure. The pose error and the feed-forward are saturated; a joint within its margin of a
limit meets a damped spring (τ_limits).

Λ, D, N change slowly and are refreshed every `lambda_refresh_steps` steps (250 Hz). J and
the arm's block of M are sliced out of the full model by the arm's dof addresses; M⁻¹·Jᵀ
comes from MuJoCo's own factorisation over all dofs. No I/O: arrays in, torques out; the
caller has run `mj_step1` (kinematics, M, bias, velocities) first.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lfd_daemon.config import RobotConfig
from lfd_daemon.robot.model import PandaIndex
from lfd_daemon.robot.safety import clip


class ImpedanceController:
    """Holds views on one MjData and preallocated arrays; `compute` is the 1 kHz law."""

    def __init__(
        self, m: mujoco.MjModel, d: mujoco.MjData, idx: PandaIndex, cfg: RobotConfig
    ) -> None:
        self.m, self.d, self.site = m, d, idx.tcp_site
        nv = m.nv
        arm = idx.arm_dof
        self.jac = np.zeros((6, nv))
        self.jacdot = np.zeros((6, nv))
        self.site_body = int(m.site_bodyid[idx.tcp_site])
        self.jacp = self.jac[:3]
        self.jacr = self.jac[3:]
        self.J = self.jac[:, arm]  # (6, 7) view on the arm's columns
        self.JMinv = np.zeros((6, nv))  # rows of (M⁻¹·Jᵀ)ᵀ over all dofs, by MuJoCo's factor
        self.q = d.qpos[idx.arm_qpos]  # views, valid for the life of d
        self.dq = d.qvel[idx.arm_dof]
        self.bias = d.qfrc_bias[arm]
        self.damping = m.dof_damping[arm].copy()
        self.comp = np.zeros(7)  # the model's compensation: qfrc_bias + b·q̇
        self.x = d.site_xpos[idx.tcp_site]
        self.xmat = d.site_xmat[idx.tcp_site]
        self.R = self.xmat.reshape(3, 3)
        self.arm = arm
        self.K = np.array([cfg.stiffness_trans_npm] * 3 + [cfg.stiffness_rot_nmprad] * 3)
        self.sqrtK = np.diag(np.sqrt(self.K))
        self.w_min = 1.0 / cfg.max_task_inertia
        self.k_n = cfg.nullspace_stiffness_nmprad
        self.d_n = 2.0 * math.sqrt(cfg.nullspace_stiffness_nmprad)
        self.q_home = np.asarray(cfg.home_q, dtype=float)
        self.q_lo = idx.q_min + cfg.joint_limit_margin_rad
        self.q_hi = idx.q_max - cfg.joint_limit_margin_rad
        self.k_lim = cfg.joint_limit_stiffness_nmprad
        self.d_lim = cfg.joint_limit_damping_nmsprad
        self.e_max_trans = cfg.max_error_trans_m
        self.e_max_rot = cfg.max_error_rot_rad
        self.dtau_max = cfg.torque_rate_nm_per_s * float(m.opt.timestep)
        self.tau_max = idx.tau_max
        self.refresh_steps = cfg.lambda_refresh_steps
        self.Lambda = np.zeros((6, 6))
        self.D = np.zeros((6, 6))
        self.N = np.eye(7)
        # F = [K | D] · [e; ė] + sat(Λ · a_ff): stiffness, damping, inertia-weighted feed-forward
        self.KD = np.zeros((6, 12))
        self.KD[:, :6] = np.diag(self.K)
        self.z = np.zeros(12)
        self.e = self.z[:6]
        self.e_dot = self.z[6:]
        self.a_ff = np.zeros(6)
        self.F = np.zeros(6)
        self.F_ff = np.zeros(6)
        self.F_ff_max = (cfg.max_feedforward_force_n, cfg.max_feedforward_torque_nm)
        self.lam_s = cfg.singular_inertia
        self.Lambda_ff = np.zeros((6, 6))
        # null space: N·(k_n·(q_home − q) − d_n·q̇) = n_home − [k_n·N | d_n·N]·[q; q̇]
        self.n_home = np.zeros(7)
        self.N_kd = np.zeros((7, 14))
        self.qdq = np.zeros(14)
        self.quat = np.zeros(4)
        self.e_local = np.zeros(3)
        self.Jdq = np.zeros(6)
        self.Jdot_dq = np.zeros(6)
        self.tmp7 = np.zeros(7)
        self.tau_d = np.zeros(7)  # last commanded torque excluding gravity and Coriolis
        self.tau = np.zeros(7)
        self.steps = 0

    def reset(self) -> None:
        """Start again from the gravity torque and refresh Λ on the next step."""
        self.tau_d[:] = 0.0
        self.steps = 0

    def _refresh(self) -> None:
        mujoco.mj_solveM(self.m, self.d, self.JMinv, self.jac)
        Minv_JT = self.JMinv[:, self.arm].T  # (7, 6)
        J = self.J
        A = J @ Minv_JT
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        lam = 1.0 / np.maximum(w, self.w_min)  # Λ's eigenvalues, capped
        Lambda = (V * lam) @ V.T
        # near-singular directions (heavier than lam_s): damping for lam_s, no feed-forward
        S = ((V * np.sqrt(np.minimum(lam, self.lam_s))) @ V.T) @ self.sqrtK
        fade = np.clip(2.0 - lam / self.lam_s, 0.0, 1.0)
        self.Lambda_ff[:] = (V * (lam * fade)) @ V.T
        self.Lambda[:] = Lambda
        self.D[:] = S + S.T
        self.KD[:, 6:] = self.D
        self.N[:] = np.eye(7) - J.T @ (Lambda @ Minv_JT.T)  # I − Jᵀ·J̄ᵀ, J̄ = M⁻¹JᵀΛ
        self.N_kd[:, :7] = self.k_n * self.N
        self.N_kd[:, 7:] = self.d_n * self.N
        self.n_home[:] = self.N_kd[:, :7] @ self.q_home

    def compute(
        self,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
        quat_ref: np.ndarray,
        w_ref: np.ndarray,
    ) -> np.ndarray:
        """Arm torques (7,) for the reference pose, twist and linear acceleration.

        The caller has run `mj_step1`; the result is valid until the next call.
        """
        mujoco.mj_jacSite(self.m, self.d, self.jacp, self.jacr, self.site)
        if self.steps % self.refresh_steps == 0:
            self._refresh()
        self.steps += 1
        np.subtract(x_ref, self.x, out=self.e[:3])
        mujoco.mju_mat2Quat(self.quat, self.xmat)
        mujoco.mju_subQuat(self.e_local, quat_ref, self.quat)  # in the TCP frame
        np.dot(self.R, self.e_local, out=self.e[3:])
        _saturate(self.e[:3], self.e_max_trans)
        _saturate(self.e[3:], self.e_max_rot)
        np.dot(self.J, self.dq, out=self.Jdq)
        self.e_dot[:3] = v_ref
        self.e_dot[3:] = w_ref
        self.e_dot -= self.Jdq
        mujoco.mj_jacDot(self.m, self.d, self.jacdot[:3], self.jacdot[3:], self.x, self.site_body)
        np.dot(self.jacdot[:, self.arm], self.dq, out=self.Jdot_dq)
        np.negative(self.Jdot_dq, out=self.a_ff)
        self.a_ff[:3] += a_ref
        np.dot(self.Lambda_ff, self.a_ff, out=self.F_ff)
        _saturate(self.F_ff[:3], self.F_ff_max[0])
        _saturate(self.F_ff[3:], self.F_ff_max[1])
        np.dot(self.KD, self.z, out=self.F)
        self.F += self.F_ff
        tau = self.J.T @ self.F
        self.qdq[:7] = self.q
        self.qdq[7:] = self.dq
        tau += self.n_home
        tau -= self.N_kd @ self.qdq
        lim = self.tmp7  # within the margin of a limit: a damped spring pushing back
        clip(self.q, self.q_lo, self.q_hi, lim)
        lim -= self.q
        inside = lim != 0.0
        lim *= self.k_lim
        if inside.any():
            lim[inside] -= self.d_lim * self.dq[inside]
        tau += lim
        tau -= self.tau_d
        clip(tau, -self.dtau_max, self.dtau_max, tau)
        tau += self.tau_d
        comp = self.comp
        np.multiply(self.damping, self.dq, out=comp)
        comp += self.bias
        tau += comp
        clip(tau, -self.tau_max, self.tau_max, self.tau)
        np.subtract(self.tau, comp, out=self.tau_d)
        return self.tau


def _saturate(x: np.ndarray, limit: float) -> None:
    """Scale x in place to norm ≤ limit."""
    n = math.sqrt(float(x @ x))
    if n > limit:
        x *= limit / n
