"""Rendering: the textured scene, and one RGB-D frame with the hand pasted at its pose.

The hand is a flat cut-out scaled by f/z at the tip depth (apparent size ∝ 1/z), rotated in
the image plane, alpha-blended over the scene. Its depth is a gently tilted surface with a
palm bulge, equal to the tip's depth at the tip, so the truth is exact where it is measured.
A turning hand (`HandPose.quat_wxyz`) is the photo's plane turned in 3-D about the tip and
seen in perspective: a homography of the cut-out, with the plane's own depth (and the bulge).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth import depth as dm
from lfd_daemon.synth.path import project
from lfd_daemon.synth.photo import HandCutout
from lfd_daemon.synth.scene import Scene, scene_depth, surface_coords

INDEX_DIP, INDEX_TIP = 7, 8
PALM = [0, 5, 9, 13, 17]
BULGE_M = 0.008  # the back of the hand stands this much nearer than the fingertips
COLOR_NOISE = 2.0  # sensor noise, 8-bit levels


def value_noise(xy: np.ndarray, cell_m: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth noise in [0, 1] at metric coordinates `xy` (..., 2): a bilinear random lattice."""
    g = (xy - xy.reshape(-1, 2).min(0)) / cell_m
    n = np.ceil(g.reshape(-1, 2).max(0)).astype(int) + 2
    lat = rng.random((n[1], n[0]))
    i, f = np.floor(g).astype(int), g - np.floor(g)
    fx, fy = f[..., 0], f[..., 1]
    x0, y0 = i[..., 0], i[..., 1]
    top = lat[y0, x0] * (1 - fx) + lat[y0, x0 + 1] * fx
    bot = lat[y0 + 1, x0] * (1 - fx) + lat[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bot * fy


_TABLES = (
    ((150, 100, 62), True),  # wood
    ((118, 118, 124), False),  # grey laminate
    ((58, 104, 78), False),  # green cutting mat
)


def background(
    k: Intrinsics, scene: Scene, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Scene colour (H, W, 3) uint8 RGB and noise-free depth (H, W) float32 metres."""
    z, table = scene_depth(k, scene)
    uv = surface_coords(k, scene, z, table)
    base, wood = _TABLES[int(rng.integers(len(_TABLES)))]
    n_fine = value_noise(uv * 4.0, 0.05, rng)
    n_coarse = value_noise(uv, 0.25, rng)
    tex = 0.85 + 0.2 * n_coarse + 0.1 * n_fine
    t_col = np.array(base, np.float64)[None, None, :] * tex[..., None]
    if wood:
        grain = np.sin(2 * np.pi * (uv[..., 0] * 25.0 + 2.5 * n_coarse + 0.5 * uv[..., 1]))
        t_col *= (0.92 + 0.08 * grain)[..., None]
    wall = np.array(rng.uniform(175, 215, 3), np.float64)[None, None, :]
    w_col = wall * (0.9 + 0.1 * n_coarse + 0.05 * n_fine)[..., None]
    for _ in range(int(rng.integers(2, 4))):  # posters on the wall
        x0, h0 = rng.uniform(-0.8, 0.6), rng.uniform(0.3, 0.9)
        w, h = rng.uniform(0.2, 0.45), rng.uniform(0.25, 0.5)
        inside = (~table & (uv[..., 0] > x0) & (uv[..., 0] < x0 + w)
                  & (uv[..., 1] > h0) & (uv[..., 1] < h0 + h))
        col = rng.uniform(30, 230, 3) * (0.8 + 0.4 * n_fine[..., None])
        w_col = np.where(inside[..., None], col, w_col)
    rgb = np.where(table[..., None], t_col, w_col)
    shade = np.clip(1.15 - 0.12 * z, 0.7, 1.1)  # light falls off away from the lamp
    return np.clip(rgb * shade[..., None], 0, 255).astype(np.uint8), z


@dataclass(frozen=True, eq=False)
class HandPose:
    """Where the hand is drawn in one frame."""

    tip_m: np.ndarray  # (3,) tracked point in C
    roll_rad: float
    tilt_rad: tuple[float, float]
    quat_wxyz: np.ndarray | None = None  # a turning hand: the photo plane's rotation in C


def similarity(cut: HandCutout, k: Intrinsics, tip_m: np.ndarray, roll: float,
               hand_size_m: float) -> np.ndarray:
    """2×3 map from cut-out pixels to image pixels: the tip lands on its projection."""
    s = k.fx / tip_m[2] * hand_size_m / cut.hand_px
    c, sn = np.cos(roll), np.sin(roll)
    A = s * np.array([[c, -sn], [sn, c]])
    t = project(k, tip_m) - A @ cut.landmarks_px[INDEX_TIP]
    return np.hstack([A, t[:, None]])


def homography(cut: HandCutout, k: Intrinsics, tip_m: np.ndarray, quat_wxyz: np.ndarray,
               hand_size_m: float) -> np.ndarray:
    """3×3 map from cut-out pixels to image pixels: the photo's plane (x right, y down, as the
    image's at the identity) turned by `quat_wxyz` about the tip, which sits at `tip_m`."""
    s = hand_size_m / cut.hand_px  # metres per cut-out pixel
    R = qt.to_matrix(quat_wxyz)
    u_tip = cut.landmarks_px[INDEX_TIP]
    A = np.column_stack([s * R[:, 0], s * R[:, 1],
                         tip_m - s * (R[:, 0] * u_tip[0] + R[:, 1] * u_tip[1])])
    H = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]]) @ A
    return H / H[2, 2]


def apply_map(M: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Points (n, 2) through a 2×3 affine or 3×3 projective map."""
    if M.shape == (2, 3):
        return px @ M[:, :2].T + M[:, 2]
    h = px @ M[:, :2].T + M[:, 2]
    return h[:, :2] / h[:, 2:]


def plane_depth(uv: np.ndarray, k: Intrinsics, tip_m: np.ndarray,
                quat_wxyz: np.ndarray) -> np.ndarray:
    """Depth (m) at pixels `uv` (..., 2) of the plane through `tip_m` with normal R·z."""
    n = qt.to_matrix(quat_wxyz)[:, 2]
    ray = n[0] * (uv[..., 0] - k.cx) / k.fx + n[1] * (uv[..., 1] - k.cy) / k.fy + n[2]
    return float(n @ tip_m) / ray


def surface_depth(uv: np.ndarray, k: Intrinsics, pose: HandPose, lm_px: np.ndarray) -> np.ndarray:
    """Depth (m) of the hand surface at image pixels `uv` (..., 2); exactly the tip's at the tip."""
    z = pose.tip_m[2]
    tip = lm_px[INDEX_TIP]
    palm = lm_px[PALM].mean(0)
    span = np.linalg.norm(lm_px[9] - lm_px[0])

    def bulge(p: np.ndarray) -> np.ndarray:
        d2 = np.sum((p - palm) ** 2, axis=-1)
        return -BULGE_M * np.exp(-d2 / (2 * (0.7 * span) ** 2))

    if pose.quat_wxyz is not None:
        return plane_depth(uv, k, pose.tip_m, pose.quat_wxyz) + bulge(uv) - bulge(tip)
    gx = np.tan(pose.tilt_rad[0]) * z / k.fx
    gy = np.tan(pose.tilt_rad[1]) * z / k.fy
    return (z + gx * (uv[..., 0] - tip[0]) + gy * (uv[..., 1] - tip[1])
            + bulge(uv) - bulge(tip))


def dropout_disc(lm_px: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius (px) of the blanked fingertip: TIP and the depth sample towards DIP."""
    tip, dip = lm_px[INDEX_TIP], lm_px[INDEX_DIP]
    return tip + 0.25 * (dip - tip), max(float(np.linalg.norm(dip - tip)), 5.0) + 1.0


@dataclass(frozen=True, eq=False)
class Rendered:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, 0 = no reading
    landmarks_px: np.ndarray  # (21, 2)
    landmarks_m: np.ndarray  # (21, 3) in C


def render(
    cut: HandCutout,
    k: Intrinsics,
    bg_rgb: np.ndarray,
    bg_depth: np.ndarray,
    pose: HandPose,
    rng: np.random.Generator,
    *,
    hand_size_m: float,
    noise_mm: float,
    visible: bool = True,
    depth_offset_px: tuple[float, float] = (0.0, 0.0),
    tip_dropout: bool = False,
) -> Rendered:
    """One frame. `depth_offset_px` shifts the hand in depth against colour (misregistration);
    `tip_dropout` blanks the fingertip's depth while the hand stays in the image."""
    M = (similarity(cut, k, pose.tip_m, pose.roll_rad, hand_size_m) if pose.quat_wxyz is None
         else homography(cut, k, pose.tip_m, pose.quat_wxyz, hand_size_m))
    lm_px = apply_map(M, cut.landmarks_px)
    lm_m = np.column_stack([(lm_px - (k.cx, k.cy)) / (k.fx, k.fy), np.ones(21)])
    lm_m *= surface_depth(lm_px, k, pose, lm_px)[:, None]
    h, w = bg_depth.shape
    rgb = bg_rgb.astype(np.float32)
    depth = bg_depth
    if visible:
        a = _warp(cut.alpha, M, (w, h))
        a = cv2.GaussianBlur(a, (0, 0), 0.6)  # feathered edge, as a real lens leaves it
        hand = _warp(cut.rgb, M, (w, h)).astype(np.float32)
        rgb = hand * a[..., None] + rgb * (1.0 - a[..., None])
        Md = M.copy()
        if M.shape == (2, 3):
            Md[:, 2] += depth_offset_px
        else:  # shift after the projection
            Md[:2] += np.outer(depth_offset_px, M[2])
        ad = a if not any(depth_offset_px) else cv2.GaussianBlur(
            _warp(cut.alpha, Md, (w, h)), (0, 0), 0.6)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        uv = np.stack([xx - depth_offset_px[0], yy - depth_offset_px[1]], axis=-1)
        z_hand = np.where(ad > 0, surface_depth(uv, k, pose, lm_px), 0.0).astype(np.float32)
        depth = dm.composite(bg_depth, z_hand, ad, rng)
    depth = dm.add_noise(depth, rng, noise_mm)
    missing = dm.holes(depth.shape, rng)
    centre, radius = dropout_disc(lm_px)
    tip_region = dm.disc(depth.shape, centre + depth_offset_px, radius)
    # Blob holes stay off the fingertip, so its depth goes missing exactly in the episodes.
    keep_tip = tip_region & ~(rng.random(depth.shape) < 0.01)
    missing &= ~keep_tip
    if visible and tip_dropout:
        missing |= tip_region
    depth = np.where(missing, 0.0, depth).astype(np.float32)
    rgb = rgb + rng.standard_normal(rgb.shape, dtype=np.float32) * COLOR_NOISE
    return Rendered(np.clip(rgb + 0.5, 0, 255).astype(np.uint8), depth, lm_px, lm_m)


def _warp(img: np.ndarray, M: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if M.shape == (3, 3):
        return cv2.warpPerspective(img, M, size, flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.warpAffine(img, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=0)
