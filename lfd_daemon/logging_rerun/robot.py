"""The simulated Panda in Rerun: the MuJoCo model's visual geoms once, static, under each
body's entity; then, from robot samples, every body's pose (`Transform3D`, at `pose_hz`), the
joints, torques, gripper width, target with its trail and the tracking error (every sample).
`pose_hz` is 40 so that a 100 Hz state stream (execute over Zenoh) still gives ≥ 30 Hz.

The caller's loop only appends a sample (`RobotLog.add`, a few microseconds); a background
thread runs forward kinematics on its own `MjData` and sends everything in `send_columns`
batches, so logging stays off the real-time path. Samples beyond `max_pending` are dropped
and counted rather than blocking.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import rerun as rr

from lfd_daemon.config import CameraConfig
from lfd_daemon.logging_rerun import paths
from lfd_daemon.messages import RobotState
from lfd_daemon.robot.model import ARM_JOINTS, PandaIndex, index_model, load_model

if TYPE_CHECKING:
    from lfd_daemon.robot.sim import PandaSim

VISUAL_GROUPS = (0, 1)  # MuJoCo's default-visible geom groups that carry the scene (2: payload)
TRAIL_S = 1.5  # how much of the target's past its trail shows
SESSION_JOINT_HZ = 50.0  # live sessions: 14 joint series at the 250 Hz state rate would be a
# third of a 10-minute file (test_viewer_cost); the plots do not need more
TRAIL_STEP_S = 0.1  # one trail point per this much time
JOINT_FLUSH_S = 2.0  # joint series are sent this much at a time (plots only: lag is fine)
_G = mujoco.mjtGeom
TARGET_COLOR = (230, 60, 200)  # target and trail: apart from the skills' orange rollouts
EE_COLOR = (40, 200, 120)


@dataclass(frozen=True)
class RobotSample:
    """One robot state in W: what any robot source (sim, RobotState over Zenoh) can supply."""

    t: float  # s, run clock
    q: np.ndarray  # (7,) rad
    gripper_width_m: float
    tau: np.ndarray  # (7,) Nm
    ee: np.ndarray  # (3,) m
    target: np.ndarray  # (3,) m; NaN when no target is being followed
    object_pose: np.ndarray | None = None  # (7,) xyz + quaternion wxyz; None: unknown here


def body_path(m: mujoco.MjModel, body: int) -> str:
    """`world/robot/links/<body>` for the arm's bodies, `world/scene/<body>` for the rest
    (the world body's geoms, e.g. the table, are under `world/scene/<geom>`)."""
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link0")
    b = body
    while b > 0 and b != root:
        b = int(m.body_parentid[b])
    return f"{paths.LINKS}/{name}" if b == root and root >= 0 else f"{paths.SCENE}/{name}"


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(wxyz, dtype=np.float32)[..., [1, 2, 3, 0]]


def _rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    return np.clip(np.rint(m.geom_rgba[g] * 255), 0, 255).astype(np.uint8)


def _cylinder_mesh(radius: float, half_len: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z as triangles (0.23.1 has no `Cylinders3D`)."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    v = np.vstack([np.c_[ring, np.full(n, -half_len)], np.c_[ring, np.full(n, half_len)],
                   [[0, 0, -half_len], [0, 0, half_len]]])
    i, j = np.arange(n), (np.arange(n) + 1) % n
    sides = np.r_[np.c_[i, j, n + i], np.c_[j, n + j, n + i]]
    caps = np.r_[np.c_[np.full(n, 2 * n), j, i], np.c_[np.full(n, 2 * n + 1), n + i, n + j]]
    return v, np.r_[sides, caps]


def _mesh(m: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    k = int(m.geom_dataid[g])
    v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
    f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
    return m.mesh_vert[v0 : v0 + nv].copy(), m.mesh_face[f0 : f0 + nf].copy()


def geometry(m: mujoco.MjModel) -> dict[str, list[rr.AsComponents]]:
    """Archetypes per entity path, in each body's frame: boxes, capsules, ellipsoids (spheres
    too) as primitives; cylinders and meshes as `Mesh3D`. Only `VISUAL_GROUPS` are drawn."""
    out: dict[str, dict[str, list]] = {}
    for g in range(m.ngeom):
        if int(m.geom_group[g]) not in VISUAL_GROUPS or m.geom_rgba[g, 3] == 0:
            continue
        body = int(m.geom_bodyid[g])
        path = body_path(m, body)
        if body == 0:  # world geoms are static scene parts of their own
            path = f"{paths.SCENE}/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or g}"
        kinds = out.setdefault(path, {})
        t, size = int(m.geom_type[g]), m.geom_size[g]
        pos, quat = m.geom_pos[g].astype(np.float32), m.geom_quat[g]
        color = _rgba(m, g)
        if t == _G.mjGEOM_BOX:
            kinds.setdefault("boxes", []).append((size.copy(), pos, quat, color))
        elif t in (_G.mjGEOM_SPHERE, _G.mjGEOM_ELLIPSOID):
            half = np.full(3, size[0]) if t == _G.mjGEOM_SPHERE else size.copy()
            kinds.setdefault("ellipsoids", []).append((half, pos, quat, color))
        elif t == _G.mjGEOM_CAPSULE:
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, quat)
            start = pos - R.reshape(3, 3)[:, 2] * size[1]  # Rerun's capsule starts at its origin
            kinds.setdefault("capsules", []).append((size[0], 2 * size[1], start, quat, color))
        elif t in (_G.mjGEOM_CYLINDER, _G.mjGEOM_MESH):
            v, f = _cylinder_mesh(size[0], size[1]) if t == _G.mjGEOM_CYLINDER else _mesh(m, g)
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, quat)
            kinds.setdefault("meshes", []).append((v @ R.reshape(3, 3).T + pos, f, color))
        else:
            raise ValueError(f"geom {g}: type {_G(t).name} has no Rerun counterpart here")
    return {path: _archetypes(kinds) for path, kinds in out.items()}


def _archetypes(kinds: dict[str, list]) -> list[rr.AsComponents]:
    arch: list[rr.AsComponents] = []
    if b := kinds.get("boxes"):
        arch.append(rr.Boxes3D(half_sizes=[x[0] for x in b], centers=[x[1] for x in b],
                               quaternions=[_xyzw(x[2]) for x in b], colors=[x[3] for x in b],
                               fill_mode="solid"))
    if e := kinds.get("ellipsoids"):
        arch.append(rr.Ellipsoids3D(half_sizes=[x[0] for x in e], centers=[x[1] for x in e],
                                    quaternions=[_xyzw(x[2]) for x in e],
                                    colors=[x[3] for x in e], fill_mode="solid"))
    if c := kinds.get("capsules"):
        arch.append(rr.Capsules3D(radii=[x[0] for x in c], lengths=[x[1] for x in c],
                                  translations=[x[2] for x in c],
                                  quaternions=[_xyzw(x[3]) for x in c],
                                  colors=[x[4] for x in c]))
    for v, f, color in kinds.get("meshes", []):
        arch.append(rr.Mesh3D(vertex_positions=v, triangle_indices=f, albedo_factor=color))
    return arch


def log_geometry(rec: rr.RecordingStream, m: mujoco.MjModel) -> list[str]:
    """Each body's geoms, static, at `<body path>/<kind>`; returns the entity paths."""
    logged = []
    for path, arch in geometry(m).items():
        for a in arch:
            kind = type(a).__name__.lower()
            rec.log(f"{path}/{kind}", a, static=True)
            logged.append(f"{path}/{kind}")
    return logged


def moving_bodies(m: mujoco.MjModel) -> list[int]:
    """Bodies that carry visual geoms and are not the world: the ones that need a pose."""
    ids = {int(m.geom_bodyid[g]) for g in range(m.ngeom)
           if int(m.geom_group[g]) in VISUAL_GROUPS and m.geom_rgba[g, 3] > 0}
    return sorted(b for b in ids if b != 0)


class RobotLog:
    """Robot samples → Rerun, batched on a background thread (see module docstring). Every
    `send_columns` is one chunk with its own schema in the file, so batches are `flush_s`
    long: the viewer sees the arm at most that late."""

    def __init__(self, rec: rr.RecordingStream, *, pose_hz: float = 40.0,
                 joint_hz: float | None = None, flush_s: float = 0.5,
                 max_pending: int = 20_000,
                 frame_at: Callable[[float], int] | None = None) -> None:
        """`joint_hz`: joint angles and torques at most this often (None: every sample; a
        session passes `SESSION_JOINT_HZ`). `frame_at`: a session's frame at a run time
        (`RunLogger.frame_at`), so the arm also moves on the `frame` timeline, which the
        viewer opens on (without it the arm stood still there and its plots were empty)."""
        self.rec = rec
        self._frame_at = frame_at
        self.m = load_model()
        self.d = mujoco.MjData(self.m)
        self.idx: PandaIndex = index_model(self.m)
        self.bodies = moving_bodies(self.m)
        self.body_paths = [body_path(self.m, b) for b in self.bodies]
        self.pose_period_s = 1.0 / pose_hz
        self.joint_period_s = 0.0 if joint_hz is None else 1.0 / joint_hz
        self._t_joint = -np.inf
        self._joints: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.flush_s = flush_s
        self.max_pending = max_pending
        self.dropped = 0
        self._pending: list[RobotSample] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t_pose = -np.inf
        self._trail: list[tuple[float, np.ndarray]] = []
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self) -> RobotLog:
        """Log the geometry and styles (static) and start the sending thread."""
        log_geometry(self.rec, self.m)
        log_robot_style(self.rec)
        self._thread = threading.Thread(target=self._run, name="rerun-robot", daemon=True)
        self._thread.start()
        return self

    def add(self, s: RobotSample) -> None:
        """Queue one sample; the only call on the caller's (real-time) path."""
        with self._lock:
            if len(self._pending) >= self.max_pending:
                self._pending.pop(0)
                self.dropped += 1
            self._pending.append(s)

    def add_sim(self, sim: PandaSim) -> None:
        """The sim's state now against its 1 kHz reference, on the sim clock."""
        self.add(sim_sample(sim, sim.t, sim.x_ref.copy()))

    def close(self) -> None:
        """Send what is queued and stop the thread; raise what stopped it, if anything."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self.error is not None:
            raise self.error
        self._send(final=True)

    def __enter__(self) -> RobotLog:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.flush_s):
                self._send()
        except BaseException as e:  # raised again by close(), on the caller's thread
            self.error = e

    def _times(self, t: np.ndarray) -> list[rr.TimeColumn]:
        times = [rr.TimeColumn("time", duration=t)]
        if self._frame_at is not None:
            times.append(rr.TimeColumn("frame", sequence=[self._frame_at(x) for x in t]))
        return times

    def _send(self, final: bool = False) -> None:
        with self._lock:
            batch, self._pending = self._pending, []
        if batch:
            self._send_batch(batch)
        j = self._joints
        if j and (final or j[-1][0] - j[0][0] >= JOINT_FLUSH_S):
            self._send_joints()

    def _send_batch(self, batch: list[RobotSample]) -> None:
        rec = self.rec
        t = np.array([s.t for s in batch])
        ee = np.array([s.ee for s in batch], dtype=np.float64)
        tgt = np.array([s.target for s in batch], dtype=np.float64)
        width_mm = 1e3 * np.array([s.gripper_width_m for s in batch])
        for i in self._joint_rows(t):
            self._joints.append((batch[i].t, batch[i].q, batch[i].tau))
        times = self._times(t)
        # plotted in mm: the viewer's short plots drop y labels as long as "0.005"
        rec.send_columns(paths.GRIPPER, times, rr.Scalars.columns(scalars=width_mm))
        has = np.all(np.isfinite(tgt), axis=1)
        if has.any():
            err_mm = 1e3 * np.linalg.norm(tgt[has] - ee[has], axis=1)
            rec.send_columns(paths.TRACKING_ERROR, self._times(t[has]),
                             rr.Scalars.columns(scalars=err_mm))
        self._send_poses(batch, t)

    def _send_joints(self) -> None:
        """Joint angles and torques, in batches of `JOINT_FLUSH_S`: 14 series are 14 chunks
        a batch, and each chunk costs its schema in the file."""
        t = np.array([j[0] for j in self._joints])
        q = np.array([j[1] for j in self._joints], dtype=np.float64)
        tau = np.array([j[2] for j in self._joints], dtype=np.float64)
        self._joints = []
        times = self._times(t)
        for j, name in enumerate(ARM_JOINTS):
            self.rec.send_columns(f"{paths.ROBOT}/q/{name}", times,
                                  rr.Scalars.columns(scalars=q[:, j]))
            self.rec.send_columns(f"{paths.ROBOT}/tau/{name}", times,
                                  rr.Scalars.columns(scalars=tau[:, j]))

    def _joint_rows(self, t: np.ndarray) -> np.ndarray:
        if self.joint_period_s == 0.0:
            return np.arange(t.size)
        rows = []
        for i, ti in enumerate(t):
            if ti >= self._t_joint + self.joint_period_s - 1e-9:
                self._t_joint = ti
                rows.append(i)
        return np.array(rows, dtype=int)

    def _send_poses(self, batch: list[RobotSample], t: np.ndarray) -> None:
        """Forward kinematics at `pose_hz`: every body's pose, the EE, the target and trail."""
        m, d, idx = self.m, self.d, self.idx
        keep = []
        for i, s in enumerate(batch):
            if s.t >= self._t_pose + self.pose_period_s - 1e-9:
                self._t_pose = s.t
                keep.append(i)
        if not keep:
            return
        pos = np.empty((len(keep), len(self.bodies), 3), dtype=np.float32)
        quat = np.empty((len(keep), len(self.bodies), 4), dtype=np.float32)
        strips = []
        for r, i in enumerate(keep):
            s = batch[i]
            d.qpos[idx.arm_qpos] = s.q
            d.qpos[list(idx.finger_qpos)] = 0.5 * s.gripper_width_m
            if s.object_pose is not None:  # else where it was last known
                d.qpos[idx.object_qpos : idx.object_qpos + 7] = s.object_pose
            mujoco.mj_kinematics(m, d)
            pos[r] = d.xpos[self.bodies]
            quat[r] = _xyzw(d.xquat[self.bodies])
            if np.all(np.isfinite(s.target)) and (
                    not self._trail or s.t >= self._trail[-1][0] + TRAIL_STEP_S - 1e-9):
                self._trail.append((s.t, np.asarray(s.target, dtype=np.float32)))
            while self._trail and self._trail[0][0] < s.t - TRAIL_S:
                self._trail.pop(0)
            strips.append(np.array([p[1] for p in self._trail] + [np.asarray(
                s.target, dtype=np.float32)], dtype=np.float32).reshape(-1, 3))
        tk = t[keep]
        times = self._times(tk)
        for b, path in enumerate(self.body_paths):
            self.rec.send_columns(path, times, rr.Transform3D.columns(
                translation=pos[:, b], quaternion=quat[:, b]))
        ee = np.array([batch[i].ee for i in keep], dtype=np.float32)
        self.rec.send_columns(paths.EE, times, rr.Points3D.columns(positions=ee))
        tgt = np.array([batch[i].target for i in keep], dtype=np.float32)
        ok = np.all(np.isfinite(tgt), axis=1)
        if ok.any():
            self.rec.send_columns(paths.TARGET, self._times(tk[ok]),
                                  rr.Points3D.columns(positions=tgt[ok]))
            kept = [s for s, k in zip(strips, ok, strict=True) if k]
            self.rec.send_columns(
                paths.TARGET_TRAIL, self._times(tk[ok]),
                rr.LineStrips3D.columns(strips=kept).partition([1] * len(kept)))


def log_robot_style(rec: rr.RecordingStream) -> None:
    """Static colours and sizes of the robot's points and series, logged once."""
    rec.log(paths.EE, rr.Points3D.from_fields(radii=0.008, colors=[EE_COLOR]), static=True)
    rec.log(paths.TARGET, rr.Points3D.from_fields(radii=0.01, colors=[TARGET_COLOR]),
            static=True)
    rec.log(paths.TARGET_TRAIL, rr.LineStrips3D.from_fields(radii=0.002, colors=[TARGET_COLOR]),
            static=True)
    rec.log(paths.TRACKING_ERROR, rr.SeriesLines(names=["tracking error (mm)"]), static=True)
    rec.log(paths.GRIPPER, rr.SeriesLines(names=["gripper width (mm)"]), static=True)
    for name in ARM_JOINTS:
        rec.log(f"{paths.ROBOT}/q/{name}", rr.SeriesLines(names=[f"q {name}"]), static=True)
        rec.log(f"{paths.ROBOT}/tau/{name}", rr.SeriesLines(names=[f"tau {name}"]), static=True)


def sim_sample(sim: PandaSim, t: float, target: np.ndarray) -> RobotSample:
    """The in-process sim's state now, object included (copies: the sim steps on)."""
    d, idx = sim.d, sim.idx
    o = idx.object_qpos
    return RobotSample(t, d.qpos[idx.arm_qpos].copy(), sim.gripper_width(), sim.tau.copy(),
                       sim.x_tcp.copy(), target, d.qpos[o : o + 7].copy())


def state_sample(s: RobotState, t: float, target: np.ndarray,
                 object_pose: np.ndarray | None = None) -> RobotSample:
    """A state received over Zenoh (it carries no object pose)."""
    return RobotSample(t, s.q, s.gripper_width, s.tau, s.ee_position, target, object_pose)


def log_camera(rec: rr.RecordingStream, T_base_cam: np.ndarray, cam: CameraConfig) -> None:
    """The camera in W with a frustum (static) for runs without images (execute): pinhole
    from the configured intrinsics, else from the field of view."""
    rec.log(paths.CAMERA, rr.Transform3D(translation=T_base_cam[:3, 3],
                                         mat3x3=T_base_cam[:3, :3]), static=True)
    w, h = cam.width, cam.height
    if len(cam.intrinsics) == 4 and len(cam.intrinsics_size) == 2:
        s = w / cam.intrinsics_size[0]
        fx, fy, cx, cy = (v * s for v in cam.intrinsics)
    else:
        fx = fy = 0.5 * w / np.tan(np.radians(cam.hfov_deg) / 2)
        cx, cy = w / 2, h / 2
    rec.log(paths.IMAGE, rr.Pinhole(focal_length=[fx, fy], principal_point=[cx, cy], width=w,
                                    height=h, camera_xyz=rr.ViewCoordinates.RDF,
                                    image_plane_distance=0.15), static=True)
