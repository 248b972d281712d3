"""Metric 3-D hand position from one colour image (pure).

Two estimates, both placing every landmark at its own pixel at one depth z (a hand facing
the camera) unless MediaPipe's world hand fits better:

- From the person's hand template (`[tracking] hand_photo`: their open hand's landmarks, in
  metres, from a close-up photo): z from the similarity scale between the template and the
  20 landmarks other than the wrist. MediaPipe's tracking mode places the wrist 0-13 % of
  the wrist → middle-MCP span further down the forearm than its static mode does on the same
  image, at any resolution and differently per person (docs/DECISIONS.md), while the other
  landmarks agree within a few per cent; so the scale is measured without the wrist.
- From the hand size alone: MediaPipe's world landmarks are metric and camera-aligned but
  centred on the hand; rescale them to the configured hand size (wrist → middle MCP), then
  find the translation T that makes their pinhole projection match the 2-D landmarks. With
  a = (u - cx)/fx, the projection u = fx (X+Tx)/(Z+Tz) + cx is linear in T: Tx - a Tz = a Z
  - X (and likewise for y), 42 equations in 3 unknowns. On hands seen at some 30-40 px from
  wrist to middle MCP MediaPipe's world hand is often far off (flat open hands tilted by
  30-45°, palms 2 cm wide), so the fit is kept only when it reproduces the 2-D landmarks
  (reprojection RMS within `CONSISTENT_FRAC` of the span); otherwise z = hand_size / span.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.landmarks import MIDDLE_MCP, WRIST

CONSISTENT_FRAC = 0.02
NOT_WRIST = np.arange(1, 21)
_OUTLIER_FACTOR = 3.0  # landmarks this many times the median residual off are refitted without


def hand_template(px: np.ndarray, hand_size_m: float) -> np.ndarray:
    """(21, 2) template in metres from a photo's landmark pixels, centred, scaled so that
    wrist → middle MCP is `hand_size_m`."""
    span = float(np.linalg.norm(px[MIDDLE_MCP] - px[WRIST]))
    return (px - px.mean(axis=0)) * (hand_size_m / span)


def template_depth(a: np.ndarray, b: np.ndarray, template: np.ndarray) -> float:
    """Depth (m) at which `template` (21, 2; m) projects to (a, b) (21; pixels at unit depth),
    by a least-squares similarity over the landmarks but the wrist, either chirality (the
    photo may show the other side of the hand); landmarks far off the first fit (a curled
    finger) are dropped once."""
    za = a[NOT_WRIST] + 1j * b[NOT_WRIST]
    zt = template[NOT_WRIST, 0] + 1j * template[NOT_WRIST, 1]
    best = None
    for t in (zt, np.conj(zt)):
        keep = np.ones(len(za), bool)
        for _ in range(2):
            pa, pt = za[keep] - za[keep].mean(), t[keep] - t[keep].mean()
            c = np.vdot(pt, pa) / np.vdot(pt, pt).real
            res = np.abs(za - za[keep].mean() - c * (t - t[keep].mean()))
            keep = res <= _OUTLIER_FACTOR * max(float(np.median(res)), 1e-12)
        rms = float(np.sqrt(np.mean(res[keep] ** 2))) / abs(c)
        if best is None or rms < best[0]:
            best = (rms, abs(c))
    return 1.0 / best[1]


def monocular_landmarks(
    px: np.ndarray, world: np.ndarray, k: Intrinsics, hand_size_m: float,
    template: np.ndarray | None = None,
) -> np.ndarray:
    """(21, 3) landmarks in C from pixels (21, 2) and MediaPipe world landmarks (21, 3)."""
    a = (px[:, 0] - k.cx) / k.fx
    b = (px[:, 1] - k.cy) / k.fy
    if template is not None:
        z = template_depth(a, b, template)
        return np.column_stack([a * z, b * z, np.full(len(px), z)])
    fitted = _world_fit(a, b, world, hand_size_m)
    span = np.hypot(a[MIDDLE_MCP] - a[WRIST], b[MIDDLE_MCP] - b[WRIST])  # at z = 1
    if span < 1e-6:
        return fitted
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.hypot(fitted[:, 0] / fitted[:, 2] - a, fitted[:, 1] / fitted[:, 2] - b)
    if np.all(fitted[:, 2] > 0) and np.sqrt(np.mean(res**2)) <= CONSISTENT_FRAC * span:
        return fitted
    z = hand_size_m / span
    return np.column_stack([a * z, b * z, np.full(len(px), z)])


def _world_fit(a: np.ndarray, b: np.ndarray, world: np.ndarray, hand_size_m: float) -> np.ndarray:
    """The rescaled world hand translated so its projection best matches (a, b)."""
    size = np.linalg.norm(world[MIDDLE_MCP] - world[WRIST])
    W = world * (hand_size_m / size) if size > 1e-6 else world
    return W + fit_translation(a, b, W)


def fit_translation(a: np.ndarray, b: np.ndarray, W: np.ndarray) -> np.ndarray:
    """The translation T (3,) whose W + T projects best onto (a, b) (pixels at unit depth)."""
    n = len(a)
    A = np.zeros((2 * n, 3))
    A[:n, 0] = 1.0
    A[:n, 2] = -a
    A[n:, 1] = 1.0
    A[n:, 2] = -b
    rhs = np.concatenate([a * W[:, 2] - W[:, 0], b * W[:, 2] - W[:, 1]])
    T, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return T
