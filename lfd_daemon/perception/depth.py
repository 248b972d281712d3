"""Depth at the hand surface, and deprojection (pure).

A landmark pixel often sits on the hand's silhouette (the fingertip, landmark 8, most of all),
so its own depth pixel may belong to the background. We sample a small patch a quarter of the
way from each TIP towards its DIP, keep only pixels within a band around the hand's median
depth, and take a low percentile (the hand is the nearest surface there). A landmark whose
reading still disagrees with the hand is dropped.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.landmarks import DIPS, TIPS

_R = 3  # patch half-size, pixels
_OFFS = np.stack(np.meshgrid(np.arange(-_R, _R + 1), np.arange(-_R, _R + 1)), -1).reshape(-1, 2)


def sample_points(px: np.ndarray, tip_fraction: float) -> np.ndarray:
    """(21, 2) pixels where each landmark's depth is read: tips moved towards their DIPs."""
    out = px.copy()
    out[TIPS] = px[TIPS] + tip_fraction * (px[DIPS] - px[TIPS])
    return out


def landmark_depths(
    depth_m: np.ndarray,
    px: np.ndarray,
    *,
    tip_fraction: float = 0.25,
    band_m: float = 0.03,
    percentile: float = 20.0,
    outlier_m: float = 0.05,
) -> tuple[np.ndarray, float]:
    """Per-landmark depth (21,) in metres (NaN where unusable) and the hand's median depth.

    `depth_m` is (H, W) metres aligned to colour, 0 where there is no reading.
    """
    h, w = depth_m.shape
    # a landmark without pixels (NaN: a hand from Pose has no fingers) reads nothing
    centres = np.rint(np.nan_to_num(sample_points(px, tip_fraction), nan=-1e6)).astype(np.int64)
    uv = centres[:, None, :] + _OFFS[None, :, :]  # (21, P, 2)
    inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
    u = np.clip(uv[..., 0], 0, w - 1)
    v = np.clip(uv[..., 1], 0, h - 1)
    z = depth_m[v, u].astype(np.float64)
    z[~inside | ~np.isfinite(z) | (z <= 0)] = np.nan
    if np.all(np.isnan(z)):
        return np.full(21, np.nan), float("nan")
    # Hand depth: median of the per-landmark nearest-surface readings, robust to a few
    # landmarks whose patch falls entirely on the background.
    near = _row_percentile(z, percentile)
    z_hand = float(np.median(near[np.isfinite(near)]))
    z[np.abs(z - z_hand) > band_m] = np.nan
    zl = _row_percentile(z, percentile)
    zl[np.abs(zl - z_hand) > outlier_m] = np.nan
    return zl, z_hand


def _row_percentile(z: np.ndarray, q: float) -> np.ndarray:
    """Lower q-th percentile of each row, ignoring NaN (NaN for an empty row).

    A sort beats `np.nanpercentile` tenfold on these small patches.
    """
    n = np.count_nonzero(~np.isnan(z), axis=1)
    zs = np.sort(np.where(np.isnan(z), np.inf, z), axis=1)  # NaN-free rows first
    idx = np.floor(q / 100.0 * np.maximum(n - 1, 0)).astype(np.int64)
    out = zs[np.arange(len(z)), idx]
    out[n == 0] = np.nan
    return out


def deproject(px: np.ndarray, z: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Pixels (N, 2) at depths (N,) → points (N, 3) in camera frame C (pinhole, undistorted)."""
    x = (px[:, 0] - k.cx) / k.fx * z
    y = (px[:, 1] - k.cy) / k.fy * z
    return np.stack([x, y, z], axis=-1)
