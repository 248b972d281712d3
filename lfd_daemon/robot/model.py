"""Load the project's Panda MJCF and resolve every name the controller needs to an address.

The scene has more degrees of freedom than the arm (fingers, a free object, a payload), so
nothing may assume the arm is the whole model: joints are found by name and mapped through
`jnt_qposadr`/`jnt_dofadr`, and the arm's Jacobian columns are a slice of `nv`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lfd_daemon.errors import ConfigError

MODEL_PATH = Path(__file__).with_name("panda.xml")
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_left", "finger_right")


@dataclass(frozen=True)
class PandaIndex:
    """Addresses in one compiled model; arm slices index qpos, qvel/Jacobian columns, ctrl."""

    arm_qpos: slice
    arm_dof: slice
    arm_ctrl: slice
    finger_qpos: tuple[int, int]
    finger_ctrl: tuple[int, int]
    tcp_site: int
    hand_body: int
    object_body: int
    object_qpos: int
    object_dof: int
    payload_body: int
    payload_qpos: int
    payload_dof: int
    payload_eq: int
    q_min: np.ndarray  # (7,) rad
    q_max: np.ndarray  # (7,) rad
    tau_max: np.ndarray  # (7,) Nm


def _id(m: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, obj, name)
    if i < 0:
        raise ConfigError(f"robot model has no {obj.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return i


def _consecutive(addrs: list[int], what: str) -> slice:
    if addrs != list(range(addrs[0], addrs[0] + len(addrs))):
        raise ConfigError(f"robot model: the arm's {what} addresses are not consecutive: {addrs}")
    return slice(addrs[0], addrs[0] + len(addrs))


def load_model(path: Path = MODEL_PATH) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(path))


def index_model(m: mujoco.MjModel) -> PandaIndex:
    J = mujoco.mjtObj
    joints = [_id(m, J.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    acts = [_id(m, J.mjOBJ_ACTUATOR, n) for n in ARM_JOINTS]
    fingers = [_id(m, J.mjOBJ_JOINT, n) for n in FINGER_JOINTS]
    obj_joint = _id(m, J.mjOBJ_JOINT, "object")
    payload_joint = _id(m, J.mjOBJ_JOINT, "payload")
    return PandaIndex(
        arm_qpos=_consecutive([int(m.jnt_qposadr[j]) for j in joints], "qpos"),
        arm_dof=_consecutive([int(m.jnt_dofadr[j]) for j in joints], "dof"),
        arm_ctrl=_consecutive(acts, "actuator"),
        finger_qpos=(int(m.jnt_qposadr[fingers[0]]), int(m.jnt_qposadr[fingers[1]])),
        finger_ctrl=(
            _id(m, J.mjOBJ_ACTUATOR, FINGER_JOINTS[0]),
            _id(m, J.mjOBJ_ACTUATOR, FINGER_JOINTS[1]),
        ),
        tcp_site=_id(m, J.mjOBJ_SITE, "tcp"),
        hand_body=_id(m, J.mjOBJ_BODY, "hand"),
        object_body=_id(m, J.mjOBJ_BODY, "object"),
        object_qpos=int(m.jnt_qposadr[obj_joint]),
        object_dof=int(m.jnt_dofadr[obj_joint]),
        payload_body=_id(m, J.mjOBJ_BODY, "payload"),
        payload_qpos=int(m.jnt_qposadr[payload_joint]),
        payload_dof=int(m.jnt_dofadr[payload_joint]),
        payload_eq=_id(m, J.mjOBJ_EQUALITY, "payload"),
        q_min=m.jnt_range[joints, 0].copy(),
        q_max=m.jnt_range[joints, 1].copy(),
        tau_max=m.actuator_ctrlrange[acts, 1].copy(),
    )
