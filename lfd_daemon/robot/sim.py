"""The simulated Panda: a 1 kHz loop of target safety, interpolation, impedance control, MuJoCo.

Not thread-safe and not paced: the `lfd-daemon sim` shell owns the clock, calls `submit` with
receive times on the sim clock (`t`), and `step`s in small batches.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lfd_daemon.config import RobotConfig, check_robot
from lfd_daemon.errors import ConfigError
from lfd_daemon.messages import RobotState, Target, TargetKind
from lfd_daemon.robot.impedance import ImpedanceController
from lfd_daemon.robot.interpolation import HermiteSegment
from lfd_daemon.robot.model import PandaIndex, index_model, load_model
from lfd_daemon.robot.safety import (
    OrientationShaper,
    ReferenceShaper,
    TargetGate,
    Verdict,
    clamp_to_box,
    limit_tilt,
)

OBJECT_HALF_SIZE_M = 0.02  # the box's narrow side and height (panda.xml); its length is twice
OBJECT_REACH_MARGIN_M = 0.1  # an object may lie this far beyond the workspace's x, y
MAX_TARGET_GAP_S = 0.1  # targets further apart start a new stream
OFFSET_LEAK = 1e-3  # s per s: the sender-clock offset may grow this fast (drift, stalls)


class PandaSim:
    """The Panda, its gripper, a table and a box; x_ref/v_ref/quat_ref are the 1 kHz reference."""

    def __init__(self, cfg: RobotConfig) -> None:
        self.cfg = cfg
        self.m = load_model()
        self.d = mujoco.MjData(self.m)
        self.idx = index_model(self.m)
        check_config(cfg, self.idx)
        self.dt = float(self.m.opt.timestep)
        self.controller = ImpedanceController(self.m, self.d, self.idx, cfg)
        self.gate = TargetGate(cfg)
        self.x_tcp = np.zeros(3)  # TCP at the instant of the last control step
        self.shaper = ReferenceShaper(cfg, self.dt, x_arm=self.x_tcp)
        self.orient = OrientationShaper(cfg, self.dt)
        self.q_down = np.asarray(cfg.gripper_down_quat_wxyz, dtype=float)
        self.max_tilt_rad = math.radians(cfg.max_tilt_deg)
        self.tilt_clamped = 0  # targets turned back to the tilt limit
        self.segment = HermiteSegment(cfg.max_accel_mps2)
        self.lo = np.asarray(cfg.workspace_min_m, dtype=float)
        self.hi = np.asarray(cfg.workspace_max_m, dtype=float)
        self.t_ctrl = 0.0  # time of the last control step
        self.payload_mass_kg = float(self.m.body_mass[self.idx.payload_body])
        self.reset()
        if np.any(self.x_tcp < self.lo) or np.any(self.x_tcp > self.hi):
            raise ConfigError(
                f"robot: the home pose's TCP {self.x_tcp.round(3).tolist()} m is outside the "
                f"workspace box {list(cfg.workspace_min_m)}..{list(cfg.workspace_max_m)}"
            )

    # -- references, for tests and logging -------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.d.time)

    @property
    def x_ref(self) -> np.ndarray:
        return self.shaper.x

    @property
    def v_ref(self) -> np.ndarray:
        return self.shaper.v

    @property
    def a_ref(self) -> np.ndarray:
        return self.shaper.a

    @property
    def quat_ref(self) -> np.ndarray:
        return self.orient.q

    @property
    def tau(self) -> np.ndarray:
        return self.controller.tau

    @property
    def holding(self) -> bool:
        return not self._tracking

    # -- commands ----------------------------------------------------------------------------
    def reset(self, object_pos: np.ndarray | None = None, object_yaw_rad: float = 0.0) -> None:
        """Home pose, gripper open, the object on the table at object_pos (xy, or xyz), turned
        about the vertical by object_yaw_rad (0: its long side along base x, so the fingers
        of the gripper pointing down at yaw 0 close across its narrow side)."""
        m, d, idx, cfg = self.m, self.d, self.idx, self.cfg
        self.gate.clock_restarts(self.t)
        mujoco.mj_resetData(m, d)
        d.qpos[idx.arm_qpos] = cfg.home_q
        for a in idx.finger_qpos:
            d.qpos[a] = cfg.gripper_max_width_m / 2.0
        pos = np.array(cfg.object_pos_m if object_pos is None else object_pos, dtype=float)
        if pos.shape == (2,):
            pos = np.append(pos, OBJECT_HALF_SIZE_M)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"object position must be 2 or 3 finite numbers, got {pos}")
        lo = np.append(self.lo[:2] - OBJECT_REACH_MARGIN_M, OBJECT_HALF_SIZE_M)
        hi = np.append(self.hi[:2] + OBJECT_REACH_MARGIN_M, self.hi[2])
        if np.any(pos < lo) or np.any(pos > hi):  # e.g. 1e300: MuJoCo's state would blow up
            raise ValueError(f"object position {pos.round(3).tolist()} m must be on the table "
                             f"within {OBJECT_REACH_MARGIN_M:g} m of the workspace: "
                             f"{lo.round(3).tolist()} .. {hi.round(3).tolist()}")
        yaw = float(object_yaw_rad)
        if not (math.isfinite(yaw) and abs(yaw) <= 2 * math.pi):
            raise ValueError(f"object yaw {yaw!r} rad must be a finite angle within ±2π")
        o = idx.object_qpos
        d.qpos[o : o + 3] = pos
        d.qpos[o + 3 : o + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self._park_payload()
        mujoco.mj_forward(m, d)
        self.x_tcp[:] = d.site_xpos[idx.tcp_site]
        q_tcp = np.zeros(4)
        mujoco.mju_mat2Quat(q_tcp, d.site_xmat[idx.tcp_site])
        self.controller.reset()
        self.gate.reset()
        self.shaper.reset(self.x_tcp)
        self.orient.reset(q_tcp)
        self.segment.hold(self.t, self.shaper.x)
        self._tracking = False
        self._t_sent_prev = -math.inf
        self._offset = 0.0
        self._p_prev = np.zeros(3)
        self._v_prev = np.zeros(3)
        self.gripper_goal_m = cfg.gripper_max_width_m
        self.gripper_cmd_m = cfg.gripper_max_width_m
        d.ctrl[idx.finger_ctrl[0]] = d.ctrl[idx.finger_ctrl[1]] = 0.5 * self.gripper_cmd_m
        self._force_steps = 0
        self.t_ctrl = self.t

    def submit(self, target: Target, t_recv: float) -> bool:
        """Validate and apply one target received at t_recv (sim clock); False if not used."""
        t_now = self.t
        if self.gate.judge(target, t_recv, t_now) is not Verdict.ACCEPTED:
            return False
        w = target.gripper_width
        if not math.isnan(w):
            self.gripper_goal_m = min(max(float(w), 0.0), self.cfg.gripper_max_width_m)
        if target.kind == TargetKind.HOLD:
            self.hold()
        elif target.kind == TargetKind.POSE:
            self._new_segment(target, min(t_recv, t_now), t_now)
        return True

    def _new_segment(self, target: Target, t_recv: float, t_now: float) -> None:
        p = np.array(target.position, dtype=float)
        v = np.array(target.velocity, dtype=float)
        clamp_to_box(p, v, self.lo, self.hi)
        dt_sent = target.t_sent - self._t_sent_prev
        lag = t_recv - target.t_sent  # sim clock − sender clock, plus this target's latency
        if self._tracking and 0.0 < dt_sent <= MAX_TARGET_GAP_S:
            # place the target at its send time plus the least latency seen, not at its
            # arrival: network and scheduling jitter then do not shake the path in time
            self._offset = min(self._offset + OFFSET_LEAK * dt_sent, lag)
            t_end = target.t_sent + self._offset
            self.segment.set(t_end - dt_sent, dt_sent, self._p_prev, self._v_prev, p, v)
        else:  # a stream starts (again): from the reference's own state
            self._offset = lag
            T = self.cfg.target_period_s
            p_end = p + v * (t_now + T - t_recv)
            clamp_to_box(p_end, v, self.lo, self.hi)
            self.segment.set(t_now, T, self.shaper.x, self.shaper.v, p_end, v)
        self._t_sent_prev = target.t_sent
        self._p_prev[:] = p
        self._v_prev[:] = v
        q = np.asarray(target.quat_wxyz, dtype=float)
        q, clamped = limit_tilt(q / np.linalg.norm(q), self.q_down, self.max_tilt_rad)
        self.tilt_clamped += clamped
        self.orient.set_goal(q)
        self._tracking = True

    def hold(self) -> None:
        """Stop at the acceleration limit and hold the reached pose."""
        self._tracking = False

    def arm(self, armed: bool) -> None:
        """Disarmed: stop as `hold` does and drop every target until armed again."""
        self.gate.arm(armed)
        self._tracking = False

    def apply_external_force(self, f_world: np.ndarray, duration_s: float) -> None:
        """Push the hand with f_world (N, at its centre of mass) for duration_s."""
        self.d.xfrc_applied[self.idx.hand_body, :3] = f_world
        self.d.xfrc_applied[self.idx.hand_body, 3:] = 0.0
        self._force_steps = max(1, round(duration_s / self.dt))

    def attach_payload(self, mass_kg: float) -> None:
        """Weld an unmodelled point mass to the TCP: the physics carries it, the controller's
        gravity compensation (qfrc_bias on the arm's dofs) does not know it."""
        m, d, idx = self.m, self.d, self.idx
        scale = mass_kg / self.payload_mass_kg
        m.body_mass[idx.payload_body] = mass_kg
        m.body_inertia[idx.payload_body] *= scale
        self.payload_mass_kg = mass_kg
        m.body_gravcomp[idx.payload_body] = 0.0
        a, v = idx.payload_qpos, idx.payload_dof
        d.qpos[a : a + 3] = d.site_xpos[idx.tcp_site]
        d.qpos[a + 3 : a + 7] = d.xquat[idx.hand_body]
        d.qvel[v : v + 6] = 0.0
        tcp_in_hand = m.site_pos[idx.tcp_site]
        m.eq_data[idx.payload_eq, :3] = 0.0  # anchor at the payload's origin
        m.eq_data[idx.payload_eq, 3:6] = tcp_in_hand  # payload pose in the hand frame
        m.eq_data[idx.payload_eq, 6:10] = (1.0, 0.0, 0.0, 0.0)
        d.eq_active[idx.payload_eq] = 1

    def _park_payload(self) -> None:
        m, d, idx = self.m, self.d, self.idx
        d.eq_active[idx.payload_eq] = 0
        m.body_gravcomp[idx.payload_body] = 1.0
        a = idx.payload_qpos
        d.qpos[a : a + 3] = (0.0, 0.0, -1.0)
        d.qpos[a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)

    # -- the loop ----------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """n control steps of dt: deadman, interpolation, limits, impedance, mj_step."""
        m, d, idx = self.m, self.d, self.idx
        finger_step = self.cfg.gripper_speed_mps * self.dt
        for _ in range(n):
            t = float(d.time)
            if self._tracking and t - self.gate.t_last > self.cfg.deadman_s:
                self._tracking = False
            if self._tracking:
                x_h, v_h, a_h = self.segment.eval(t)
                self.shaper.track(x_h, v_h, a_h)
            else:
                self.shaper.brake()
            self.orient.step()
            err = self.gripper_goal_m - self.gripper_cmd_m
            if err != 0.0:
                self.gripper_cmd_m += min(max(err, -finger_step), finger_step)
                d.ctrl[idx.finger_ctrl[0]] = 0.5 * self.gripper_cmd_m
                d.ctrl[idx.finger_ctrl[1]] = 0.5 * self.gripper_cmd_m
            mujoco.mj_step1(m, d)
            self.t_ctrl = t
            self.x_tcp[:] = d.site_xpos[idx.tcp_site]
            d.ctrl[idx.arm_ctrl] = self.controller.compute(
                self.shaper.x, self.shaper.v, self.shaper.a, self.orient.q, self.orient.w
            )
            mujoco.mj_step2(m, d)
            if self._force_steps:
                self._force_steps -= 1
                if not self._force_steps:
                    d.xfrc_applied[idx.hand_body] = 0.0

    # -- read-outs ---------------------------------------------------------------------------
    def state(self) -> RobotState:
        """The state at the current time (forward kinematics of the current qpos)."""
        m, d, idx = self.m, self.d, self.idx
        mujoco.mj_kinematics(m, d)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[idx.tcp_site])
        return RobotState(
            last_seq=self.gate.last_seq,
            t=self.t,
            q=d.qpos[idx.arm_qpos].copy(),
            dq=d.qvel[idx.arm_dof].copy(),
            tau=self.controller.tau.copy(),
            ee_position=d.site_xpos[idx.tcp_site].copy(),
            ee_quat_wxyz=quat,
            gripper_width=self.gripper_width(),
            accepted=self.gate.accepted,
            rejected=self.gate.rejected,
            dropped=self.gate.dropped,
            stream=self.gate.stream,
            disarmed=not self.gate.armed,
        )

    def gripper_width(self) -> float:
        f0, f1 = self.idx.finger_qpos
        return float(self.d.qpos[f0] + self.d.qpos[f1])

    def object_position(self) -> np.ndarray:
        o = self.idx.object_qpos
        return self.d.qpos[o : o + 3].copy()

    def object_pose(self) -> np.ndarray:
        """(7,) the object's position and orientation (wxyz)."""
        o = self.idx.object_qpos
        return self.d.qpos[o : o + 7].copy()


def check_config(cfg: RobotConfig, idx: PandaIndex) -> None:
    """ConfigError for a [robot] section the loop cannot run safely with: its ranges (also
    for a config built in code, not loaded) and the model's joint limits."""
    check_robot(cfg)
    q = np.asarray(cfg.home_q, dtype=float)
    if np.any(q < idx.q_min) or np.any(q > idx.q_max):
        raise ConfigError(f"robot.home_q {q.tolist()}: 7 angles within the joint limits")
