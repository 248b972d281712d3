"""Synthetic demonstrations in W with analytic velocities, for the skills tests."""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Segment

PICK = np.array([0.45, -0.15, 0.05])
PLACE = np.array([0.5, 0.2, 0.08])
HOME = np.array([0.3, 0.0, 0.35])
T_BASE_CAM = np.array(
    [[0.0, 0.0, 1.0, -0.3], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.6], [0.0, 0.0, 0.0, 1.0]]
)


def profile(s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Minimum-jerk progress and a bump, both with zero velocity and acceleration at 0 and 1."""
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    mjd = 30 * s**2 - 60 * s**3 + 30 * s**4
    b = 64 * s**3 * (1 - s) ** 3
    bd = 64 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2)
    return mj, mjd, b, bd


def rest_to_rest(
    start: np.ndarray, goal: np.ndarray, tau: float, n: int, lateral: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, pos, vel of a motion from rest to rest with a sideways bump (W, m)."""
    lateral = np.array([0.0, 0.0, 0.06]) if lateral is None else np.asarray(lateral)
    t = np.linspace(0.0, tau, n)
    mj, mjd, b, bd = profile(t / tau)
    d = np.asarray(goal) - np.asarray(start)
    pos = np.asarray(start) + np.outer(mj, d) + np.outer(b, lateral)
    vel = (np.outer(mjd, d) + np.outer(bd, lateral)) / tau
    return t, pos, vel


def to_camera(pos: np.ndarray, vel: np.ndarray, T_base_cam: np.ndarray = T_BASE_CAM):
    R, p = T_base_cam[:3, :3], T_base_cam[:3, 3]
    return (pos - p) @ R, vel @ R


def segment(label: str, t: np.ndarray, pos: np.ndarray, vel: np.ndarray, t0: float = 0.0,
            cycle: int = 0, T_base_cam: np.ndarray | None = None) -> Segment:
    """A segment in C (as the segmenter emits it) from W samples."""
    if T_base_cam is not None:
        pos, vel = to_camera(pos, vel, T_base_cam)
    return Segment(label, t0 + t[0], t0 + t[-1], cycle, t0 + t, pos, vel)


def pick_and_place(
    home: np.ndarray = HOME, pick: np.ndarray = PICK, place: np.ndarray = PLACE,
    fps: float = 100.0, split: float = 0.65, cycle: int = 0, t0: float = 0.0,
    T_base_cam: np.ndarray | None = None,
) -> list[Segment]:
    """reach (rest to rest), grasp, move (from rest to moving), position (moving to rest),
    release: the transport is one rest-to-rest motion split at `split` of its duration."""
    n_reach = int(1.0 * fps) + 1
    t, p, v = rest_to_rest(home, pick, 1.0, n_reach, lateral=np.array([0.0, 0.0, 0.08]))
    segs = [segment("reach", t, p, v, t0, cycle, T_base_cam)]
    t_grasp = t0 + 1.0
    segs.append(Segment("grasp", t_grasp, t_grasp, cycle))
    tau = 1.4
    n = int(tau * fps) + 1
    t, p, v = rest_to_rest(pick, place, tau, n, lateral=np.array([0.0, 0.0, 0.1]))
    k = int(round(split * (n - 1)))
    segs.append(segment("move", t[: k + 1], p[: k + 1], v[: k + 1], t_grasp + 0.3, cycle,
                        T_base_cam))
    segs.append(segment("position", t[k:], p[k:], v[k:], t_grasp + 0.3, cycle, T_base_cam))
    t_rel = t_grasp + 0.3 + tau + 0.2
    segs.append(Segment("release", t_rel, t_rel, cycle))
    return segs


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def turning(segs: list[Segment], yaw_of_t, tilt_rad: float = 0.0,
            T_base_cam: np.ndarray | None = None) -> list[Segment]:
    """`segs` with the hand's orientation attached (in C, as the session attaches it): palm
    down (`skills.orientation.DOWN`) turned about base z by yaw_of_t(t) (rad) and tilted by up
    to tilt_rad about the hand's own x on the way (a bump, back by each segment's end)."""
    import dataclasses

    from lfd_daemon import quaternion as qt
    from lfd_daemon.skills.orientation import angular_velocity, with_yaw

    q_cb = qt.conj(qt.from_matrix(np.eye(3) if T_base_cam is None else T_base_cam[:3, :3]))
    out = []
    for seg in segs:
        if seg.discrete:
            out.append(seg)
            continue
        s = (seg.t_s - seg.t_s[0]) / (seg.t_s[-1] - seg.t_s[0])
        bump = 64 * s**3 * (1 - s) ** 3 * tilt_rad
        q_w = qt.mul(with_yaw(yaw_of_t(seg.t_s)), qt.exp(np.outer(bump, [1.0, 0.0, 0.0])))
        w_w = angular_velocity(seg.t_s, q_w)
        R_cb = qt.to_matrix(q_cb)
        out.append(dataclasses.replace(seg, quat=qt.mul(q_cb, q_w), angvel=w_w @ R_cb.T))
    return out
