"""Depth-camera artefacts on a noise-free depth image (pure).

Noise: σ(z) = c·z² with c = 2.5 mm/m² by default, the figure DESIGN.md gives for a D435-class
stereo camera; the z² growth is stereo geometry (z = f·b/d, so δz = z²·δd/(f·b) for a fixed
disparity error δd). Flying pixels: on a silhouette, a stereo matcher mixes
the foreground and background depths. Holes: sparse dead pixels and small blobs.
"""

from __future__ import annotations

import numpy as np


def sigma_m(z_m: np.ndarray, coeff_mm: float = 2.5) -> np.ndarray:
    """Depth noise standard deviation (m) at depth `z_m` (m)."""
    return coeff_mm * 1e-3 * np.square(z_m)


def add_noise(z_m: np.ndarray, rng: np.random.Generator, coeff_mm: float) -> np.ndarray:
    """`z_m` plus Gaussian noise of σ(z) where z > 0; zeros stay zero."""
    noisy = z_m + rng.standard_normal(z_m.shape, dtype=np.float32) * sigma_m(z_m, coeff_mm)
    return np.where(z_m > 0, noisy, 0.0).astype(np.float32)


def composite(
    bg_m: np.ndarray,
    fg_m: np.ndarray,
    alpha: np.ndarray,
    rng: np.random.Generator,
    flying_p: float = 0.5,
) -> np.ndarray:
    """Foreground depth over background where alpha ≥ ½; on the feathered edge band, a share
    `flying_p` of pixels gets the alpha-weighted mix of both (flying pixels)."""
    out = np.where(alpha >= 0.5, fg_m, bg_m)
    edge = (alpha > 0.05) & (alpha < 0.95) & (rng.random(alpha.shape) < flying_p)
    mix = alpha * fg_m + (1.0 - alpha) * bg_m
    return np.where(edge, mix, out).astype(np.float32)


def holes(
    shape: tuple[int, int],
    rng: np.random.Generator,
    *,
    dead_p: float = 0.01,
    blobs: float = 4.0,
    radius_px: tuple[float, float] = (2.0, 8.0),
) -> np.ndarray:
    """Boolean (H, W) mask of missing readings: dead pixels plus Poisson(`blobs`) ellipses."""
    h, w = shape
    out = rng.random(shape) < dead_p
    for _ in range(int(rng.poisson(blobs))):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        ax, ay = rng.uniform(*radius_px), rng.uniform(*radius_px)
        x0, x1 = max(0, int(cx - ax)), min(w, int(cx + ax) + 1)
        y0, y1 = max(0, int(cy - ay)), min(h, int(cy + ay) + 1)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        out[y0:y1, x0:x1] |= ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 <= 1.0
    return out


def disc(shape: tuple[int, int], centre_px: np.ndarray, radius_px: float) -> np.ndarray:
    """Boolean (H, W) disc: the fingertip region blanked in a dropout episode."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    return (xx - centre_px[0]) ** 2 + (yy - centre_px[1]) ** 2 <= radius_px**2
