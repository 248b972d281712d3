"""Depth registered onto the colour image (pure): what `rs.align` does, for recordings whose
depth stream has its own intrinsics and extrinsics."""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics


def needs_alignment(kd: Intrinsics, kc: Intrinsics, R: np.ndarray, t: np.ndarray) -> bool:
    same_k = (kd.width, kd.height) == (kc.width, kc.height) and np.allclose(
        [kd.fx, kd.fy, kd.cx, kd.cy], [kc.fx, kc.fy, kc.cx, kc.cy], atol=1e-3)
    return not (same_k and np.allclose(R, np.eye(3), atol=1e-6) and np.allclose(t, 0, atol=1e-6))


def align_depth_to_color(depth_m: np.ndarray, kd: Intrinsics, kc: Intrinsics,
                         R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Reproject every depth pixel into the colour camera; nearest surface wins; 0 = no reading.

    `R`, `t` map depth-camera points into the colour camera: p_c = R p_d + t (metres).
    """
    v, u = np.nonzero(depth_m > 0)
    z = depth_m[v, u].astype(np.float64)
    p = np.stack([(u - kd.cx) / kd.fx * z, (v - kd.cy) / kd.fy * z, z])
    q = R @ p + np.asarray(t, np.float64)[:, None]
    zc = q[2]
    front = zc > 1e-6
    uc = np.rint(kc.fx * q[0, front] / zc[front] + kc.cx).astype(np.int64)
    vc = np.rint(kc.fy * q[1, front] / zc[front] + kc.cy).astype(np.int64)
    zc = zc[front]
    inside = (uc >= 0) & (uc < kc.width) & (vc >= 0) & (vc < kc.height)
    out = np.full(kc.height * kc.width, np.inf)
    np.minimum.at(out, vc[inside] * kc.width + uc[inside], zc[inside])
    out[np.isinf(out)] = 0.0
    return out.reshape(kc.height, kc.width).astype(np.float32)
