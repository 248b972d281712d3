"""A pinching hand (`synth --pinch`): the open-hand photo's thumb and index warped together.

There is no photo of a pinching hand, so the open one is bent: the index finger flexes (each
phalanx turns out of the photo's plane by `FLEX_RAD`·(1 − s) more than the one before, so in
the picture it shortens by the cosine towards its knuckle) and turns `ABDUCT_RAD`·(1 − s)
towards the thumb; the thumb swings about its CMC (landmark 1) and lengthens (at most
`MAX_STRETCH`) towards a point `CLOSED_GAP` hand sizes beside the flexed index tip, on the
thumb's side: just short of touching, where MediaPipe still sees the thumb tip's outline (a
touching one it reads about 1 cm wide; DECISIONS.md). `s` in [0, 1] is the hand's openness:
1 is the photo itself.

The picture follows its landmarks piecewise-rigidly: every pixel of the cut-out belongs
softly (Gaussian in the distance to each bone, normalised) to the bones of the hand; the
thumb's and index's bones carry their share with their own similarity (rotation and a scale
along the bone), the other bones stay. The weights live in the photo, so where a finger
leaves, the background shows, and at s = 1 the photo comes back exactly. The depth stays the
flat hand's (render.py), so the truth aperture is the distance of the warped landmarks 4
and 8 on that surface: what the image and the depth really show.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from lfd_daemon.synth.photo import HandCutout

THUMB = ((1, 2), (2, 3), (3, 4))
INDEX = ((5, 6), (6, 7), (7, 8))
MOVING = THUMB + INDEX
STILL = ((0, 1), (0, 5), (5, 9), (9, 13), (13, 17), (0, 9), (0, 13), (0, 17), (9, 10),
         (10, 11), (11, 12), (13, 14), (14, 15), (15, 16), (17, 18), (18, 19), (19, 20))
FINGERTIPS = {(3, 4), (7, 8), (11, 12), (15, 16), (19, 20)}  # the bone runs on past its tip
FLEX_RAD = np.array([0.3, 0.4, 0.2])  # index MCP, PIP, DIP flexion when pinched
ABDUCT_RAD = 0.15  # ... and the index turned in the photo's plane towards the thumb
CLOSED_GAP = 0.3  # thumb tip → index tip when pinched, in hand sizes (wrist → middle MCP)
MAX_STRETCH = 1.25  # the thumb lengthens at most this much (a short thumb stops short)
SIGMA = 0.05  # bone weights' Gaussian width, in hand sizes
_MARGIN = 0.35  # the warped region reaches this far (hand sizes) beyond the moving landmarks


def pinched_landmarks(lm_px: np.ndarray, s: float, hand_px: float) -> np.ndarray:
    """(21, 2) landmarks of the hand at openness `s` (the photo's `lm_px` at s = 1)."""
    out = lm_px.copy()
    out[6:9] = _index(lm_px, 1.0 - s)
    dip, tip = _index(lm_px, 1.0)[1:]
    along = (tip - dip) / np.linalg.norm(tip - dip)
    beside = np.array([-along[1], along[0]]) * _side(lm_px)  # ⟂ the index, the thumb's side
    goal = tip + CLOSED_GAP * hand_px * beside  # the thumb tip when pinched: beside the index's
    cmc = lm_px[1]
    v0, v1 = lm_px[4] - cmc, goal - cmc
    turn = (1.0 - s) * np.arctan2(v0[0] * v1[1] - v0[1] * v1[0], v0 @ v1)
    stretch = min(float(np.linalg.norm(v1) / np.linalg.norm(v0)), MAX_STRETCH)
    scale = 1.0 + (1.0 - s) * (stretch - 1.0)
    c, sn = np.cos(turn), np.sin(turn)
    out[2:5] = cmc + scale * (lm_px[2:5] - cmc) @ np.array([[c, sn], [-sn, c]])
    return out


def _index(lm_px: np.ndarray, closed: float) -> np.ndarray:
    """Index PIP, DIP, TIP (3, 2) with the finger flexed and turned `closed` of the way."""
    phi = np.cumsum(FLEX_RAD * closed)
    bones = np.diff(lm_px[5:9], axis=0) * np.cos(phi)[:, None]
    a = ABDUCT_RAD * closed * _side(lm_px)
    c, sn = np.cos(a), np.sin(a)
    return lm_px[5] + np.cumsum(bones, axis=0) @ np.array([[c, sn], [-sn, c]])


def _side(lm_px: np.ndarray) -> float:
    """+1 or -1: the sense of a turn about the index MCP that brings its tip towards the thumb."""
    f, t = lm_px[8] - lm_px[5], lm_px[4] - lm_px[5]
    return float(np.sign(f[0] * t[1] - f[1] * t[0]))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, beyond: float) -> np.ndarray:
    d = b - a
    t = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0 + beyond)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def _bone_map(a: np.ndarray, b: np.ndarray, a2: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """2×3 affine taking bone a→b onto a2→b2: turned and stretched along it, width kept."""
    d, d2 = b - a, b2 - a2
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    n2 = np.array([-d2[1], d2[0]]) / np.linalg.norm(d2)
    w = float(np.linalg.norm(d))
    return cv2.getAffineTransform(np.float32([a, b, a + w * n]), np.float32([a2, b2, a2 + w * n2]))


@dataclass(frozen=True, eq=False)
class PinchWarp:
    """The cut-out's moving region and each moving bone's weights there, computed once."""

    cut: HandCutout
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 of the warped region, cut-out pixels
    weights: np.ndarray  # (len(MOVING), h, w) float32: each moving bone's share
    still: np.ndarray  # (h, w) float32: the share that stays

    def at(self, s: float) -> HandCutout:
        """The cut-out at openness `s`, its landmarks warped with it."""
        cut = self.cut
        if s >= 1.0:
            return cut
        lm = pinched_landmarks(cut.landmarks_px, s, cut.hand_px)
        x0, y0, x1, y1 = self.box
        size = (x1 - x0, y1 - y0)
        alpha = cut.alpha[y0:y1, x0:x1]
        prem = cut.rgb[y0:y1, x0:x1].astype(np.float32) * alpha[..., None]
        acc_a = alpha * self.still
        acc_c = prem * self.still[..., None]
        shift = np.array([x0, y0], float)
        for (a, b), w in zip(MOVING, self.weights, strict=True):
            M = _bone_map(cut.landmarks_px[a] - shift, cut.landmarks_px[b] - shift,
                          lm[a] - shift, lm[b] - shift)
            acc_a = acc_a + cv2.warpAffine(alpha * w, M, size, flags=cv2.INTER_LINEAR)
            acc_c = acc_c + cv2.warpAffine(prem * w[..., None], M, size, flags=cv2.INTER_LINEAR)
        rgb = cut.rgb.copy()
        out_a = cut.alpha.copy()
        rgb[y0:y1, x0:x1] = np.clip(acc_c / np.maximum(acc_a, 1e-6)[..., None] + 0.5,
                                    0, 255).astype(np.uint8)
        out_a[y0:y1, x0:x1] = np.clip(acc_a, 0.0, 1.0)
        return dataclasses.replace(cut, rgb=rgb, alpha=out_a, landmarks_px=lm)


def pinch_warp(cut: HandCutout) -> PinchWarp:
    """The warp of `cut`'s thumb and index, ready to draw at any openness."""
    lm = cut.landmarks_px
    closed = pinched_landmarks(lm, 0.0, cut.hand_px)
    moving = np.concatenate([lm[1:9], closed[1:9]])
    m = _MARGIN * cut.hand_px
    h, w = cut.alpha.shape
    x0, y0 = np.maximum(np.floor(moving.min(0) - m).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(moving.max(0) + m).astype(int) + 1, (w, h))
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    p = np.stack([xx, yy], axis=-1)
    d = np.stack([_segment_distance(p, lm[a], lm[b], 1.0 if (a, b) in FINGERTIPS else 0.0)
                  for a, b in MOVING + STILL])
    sigma = SIGMA * cut.hand_px
    e = np.exp(-((d - d.min(axis=0)) ** 2) / (2.0 * sigma**2))
    share = (e / e.sum(axis=0)).astype(np.float32)
    n = len(MOVING)
    return PinchWarp(cut, (int(x0), int(y0), int(x1), int(y1)), share[:n],
                     share[n:].sum(axis=0))


@dataclass(frozen=True)
class PinchSchedule:
    """The hand's openness over time: min-jerk moves between keyframes (t s, openness)."""

    keys: tuple[tuple[float, float], ...]

    def openness(self, t_s: np.ndarray) -> np.ndarray:
        t_s = np.asarray(t_s, float)
        keys = np.array(self.keys, float)
        out = np.full(t_s.shape, keys[0, 1])
        for (ta, sa), (tb, sb) in zip(keys[:-1], keys[1:], strict=True):
            u = np.clip((t_s - ta) / max(tb - ta, 1e-9), 0.0, 1.0)
            step = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
            out = np.where(t_s >= ta, sa + (sb - sa) * step, out)
        return out


def sample_schedule(reach: list[tuple[float, float]], grasp_t: tuple[float, ...],
                    release_t: tuple[float, ...], rng: np.random.Generator) -> PinchSchedule:
    """Per cycle: open, half-closed while reaching (the hand pre-shapes, openness 0.4-0.7),
    closed by the grasp keyword's onset, held closed to the release, open 0.6 s after it.
    `reach` holds each cycle's (t_start, t_end)."""
    keys: list[tuple[float, float]] = [(0.0, 1.0)]
    for (r0, r1), g, r in zip(reach, grasp_t, release_t, strict=True):
        pre = float(rng.uniform(0.4, 0.7))
        keys += [(r0, 1.0), (r0 + 0.45 * (r1 - r0), pre), (g - 0.4, pre), (g, 0.0),
                 (r, 0.0), (r + 0.6, 1.0)]
    return PinchSchedule(tuple(keys))
