"""The project's Panda MJCF: the published numbers, and addresses resolved by name."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lfd_daemon.config import RobotConfig
from lfd_daemon.errors import ConfigError
from lfd_daemon.robot.model import MODEL_PATH, index_model, load_model

# Franka Control Interface documentation, "Robot and interface specifications"
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
TAU_MAX = [87, 87, 87, 87, 12, 12, 12]
# Gaz et al., RA-L 2019, identified link masses of links 1-7
LINK_MASS_KG = [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model()


def test_published_limits_armature_damping_timestep(model) -> None:
    idx = index_model(model)
    np.testing.assert_array_equal(idx.q_min, Q_MIN)
    np.testing.assert_array_equal(idx.q_max, Q_MAX)
    np.testing.assert_array_equal(idx.tau_max, TAU_MAX)
    np.testing.assert_array_equal(model.dof_armature[idx.arm_dof], 0.1)
    np.testing.assert_array_equal(model.dof_damping[idx.arm_dof], 1.0)
    assert model.opt.timestep == 0.001
    # motors: ctrl is torque, clamped to the limits
    assert np.all(model.actuator_ctrllimited[idx.arm_ctrl])
    np.testing.assert_array_equal(model.actuator_gear[idx.arm_ctrl, 0], 1.0)
    masses = [model.body_mass[model.body(f"link{i}").id] for i in range(1, 8)]
    np.testing.assert_allclose(masses, LINK_MASS_KG, atol=1e-6)


def test_kinematics_match_the_dh_parameters_at_home(model) -> None:
    """Home pose TCP from the published DH chain (flange 0.107 m, hand 0.1034 m) by hand."""
    d = mujoco.MjData(model)
    idx = index_model(model)
    q = np.array(RobotConfig().home_q)
    d.qpos[idx.arm_qpos] = q
    mujoco.mj_kinematics(model, d)
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088, 0]
    dd = [0.333, 0, 0.316, 0, 0.384, 0, 0, 0.107 + 0.1034]
    al = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0]
    T = np.eye(4)
    for i in range(8):
        ca, sa = np.cos(al[i]), np.sin(al[i])
        th = q[i] if i < 7 else -np.pi / 4
        ct, st = np.cos(th), np.sin(th)
        T = T @ np.array([[ct, -st, 0, a[i]], [st * ca, ct * ca, -sa, -dd[i] * sa],
                          [st * sa, ct * sa, ca, dd[i] * ca], [0, 0, 0, 1]])
    np.testing.assert_allclose(d.site_xpos[idx.tcp_site], T[:3, 3], atol=1e-6)
    np.testing.assert_allclose(d.site_xmat[idx.tcp_site].reshape(3, 3), T[:3, :3], atol=1e-6)
    # home: gripper pointing down, as the config's down quaternion says
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[idx.tcp_site])
    assert abs(abs(quat @ RobotConfig().gripper_down_quat_wxyz) - 1.0) < 1e-6


def test_arm_columns_are_a_slice_of_a_larger_model(model) -> None:
    """The free object and the payload add dofs; the arm's Jacobian is 7 of nv columns."""
    idx = index_model(model)
    assert model.nv == 7 + 2 + 6 + 6 and model.nq == 7 + 2 + 7 + 7
    assert idx.arm_dof == slice(0, 7) and idx.object_dof not in range(7)
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, d, jacp, jacr, idx.tcp_site)
    outside = np.ones(model.nv, bool)
    outside[idx.arm_dof] = False
    outside[list(idx.finger_qpos)] = False  # finger dofs sit at the same addresses here
    assert not np.any(jacp[:, outside]) and not np.any(jacr[:, outside])
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, M)  # MuJoCo 4.0 signature: (m, d, dst)
    arm_M = M[idx.arm_dof, idx.arm_dof]
    np.testing.assert_allclose(arm_M, arm_M.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(arm_M) > 0.1 - 1e-9)  # armature alone gives 0.1
    assert not np.any(M[idx.arm_dof, idx.object_dof : idx.object_dof + 6])


def test_scene_has_table_object_gripper_with_contacts(model) -> None:
    d = mujoco.MjData(model)
    idx = index_model(model)
    mujoco.mj_forward(model, d)
    o = idx.object_qpos
    np.testing.assert_allclose(d.qpos[o : o + 3], [0.5, 0.0, 0.02])
    for _ in range(200):
        mujoco.mj_step(model, d)
    assert abs(d.qpos[o + 2] - 0.02) < 1e-3  # rests on the table
    for name in ("table", "object", "left_pad", "right_pad"):
        g = model.geom(name)
        assert g.contype[0] and g.conaffinity[0]
    assert model.geom("object").friction[0] > 0.5


def test_a_model_without_a_needed_name_is_a_config_error(tmp_path) -> None:
    xml = MODEL_PATH.read_text().replace('name="tcp"', 'name="flange_tcp"')
    path = tmp_path / "panda.xml"
    path.write_text(xml)
    with pytest.raises(ConfigError, match="no site 'tcp'"):
        index_model(load_model(path))
