"""A real hand cut out of a photo on a plain background, ready to be composited.

The photo's background colour is taken from its border; pixels far from it (in Lab, with
lightness weighted down so soft shadows stay background) are the hand. Where the hand's arm
leaves the photo, the edge is replicated outwards so the composited arm reaches the frame
border instead of ending in a cut.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from lfd_daemon.errors import InputError

WRIST, MIDDLE_MCP, INDEX_TIP = 0, 9, 8
_BORDER_FRAC = 0.02  # width of the border strip that samples the background, of the short side
_PLAIN_FRAC = 0.55  # at least this share of the border must be close to the background colour
_PLAIN_DIST = 8.0  # weighted Lab distance that counts as "close" to the background
_MAX_AREA = 6.0  # a cut-out larger than this × (wrist → middle MCP)² is not just a hand
_TOUCH_FRAC = 0.03  # the mask covers this share of an edge → the arm leaves the photo there


@dataclass(frozen=True, eq=False)
class HandCutout:
    """The hand as RGB + alpha at a working resolution, with its 21 landmarks in those pixels."""

    name: str
    rgb: np.ndarray  # (h, w, 3) uint8
    alpha: np.ndarray  # (h, w) float32 0..1
    landmarks_px: np.ndarray  # (21, 2) in cutout pixels
    index_tip_visible: bool
    landmark_source: str  # "annotations.json" | "mediapipe"
    handedness: int = 0  # MediaPipe's label of the photo's hand: 0 "Left", 1 "Right"

    @property
    def hand_px(self) -> float:
        """Wrist → middle MCP in cutout pixels: the span that `hand_size_m` names."""
        return float(np.linalg.norm(self.landmarks_px[MIDDLE_MCP] - self.landmarks_px[WRIST]))


def read_photo(path: Path) -> tuple[np.ndarray, dict | None]:
    """The upright RGB photo and its entry in an `annotations.json` beside it (if any)."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"cannot read photo {path} (missing or not an image)")
    ann = None
    ann_file = path.parent / "annotations.json"
    if ann_file.is_file():
        try:
            ann = json.loads(ann_file.read_text()).get("photos", {}).get(path.name)
        except (OSError, ValueError, AttributeError):
            ann = None
    if ann and ann.get("rotate_180_for_upright"):
        bgr = cv2.rotate(bgr, cv2.ROTATE_180)
    return np.ascontiguousarray(bgr[..., ::-1]), ann


def detect_landmarks(rgb: np.ndarray) -> tuple[np.ndarray, int] | None:
    """MediaPipe Hands (static image) on the photo: (21, 2) pixels and the handedness label
    (0 "Left", 1 "Right"), or None if no hand."""
    from lfd_daemon.perception.mediapipe_solutions import solutions

    with solutions().hands.Hands(static_image_mode=True, max_num_hands=1,
                                  model_complexity=1, min_detection_confidence=0.5) as hands:
        res = hands.process(np.ascontiguousarray(rgb))
    if not res.multi_hand_landmarks:
        return None
    h, w = rgb.shape[:2]
    label = res.multi_handedness[0].classification[0].label
    return (np.array([(p.x * w, p.y * h) for p in res.multi_hand_landmarks[0].landmark]),
            1 if label == "Right" else 0)


def _lab(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)


def _border(img: np.ndarray, b: int) -> np.ndarray:
    return np.concatenate([img[:b].reshape(-1, img.shape[-1]), img[-b:].reshape(-1, img.shape[-1]),
                           img[:, :b].reshape(-1, img.shape[-1]),
                           img[:, -b:].reshape(-1, img.shape[-1])])


def segment(rgb: np.ndarray, landmarks_px: np.ndarray) -> np.ndarray:
    """Binary hand mask (uint8 0/1) of a photo on a plain background; InputError otherwise."""
    h, w = rgb.shape[:2]
    lab = _lab(rgb)
    b = max(2, int(round(_BORDER_FRAC * min(h, w))))
    border = _border(lab, b)
    bg = np.median(border, axis=0)
    weight = np.array([0.2, 1.0, 1.0], np.float32)  # lightness matters less: soft shadows
    d_border = np.linalg.norm((border - bg) * weight, axis=1)
    if np.mean(d_border < _PLAIN_DIST) < _PLAIN_FRAC:
        raise InputError("photo background is not plain (white, black or one colour): "
                         "cannot cut the hand out")
    d = np.linalg.norm((lab - bg) * weight, axis=2)
    d8 = np.clip(d * 2.0, 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = (d8 > max(thr, 4 * _PLAIN_DIST)).astype(np.uint8)
    k = max(3, int(round(min(h, w) / 150)) | 1)
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, ker)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, ker, iterations=2)
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    inside = np.rint(landmarks_px).astype(int)
    ok = (inside[:, 0] >= 0) & (inside[:, 0] < w) & (inside[:, 1] >= 0) & (inside[:, 1] < h)
    ids = labels[inside[ok, 1], inside[ok, 0]]
    ids = ids[ids > 0]
    if n <= 1 or ids.size < 10:
        raise InputError("could not separate the hand from the photo background")
    keep = np.isin(labels, np.unique(ids)).astype(np.uint8)
    # Fill holes: everything not reachable from the border through background is hand.
    inv = (1 - keep).astype(np.uint8)
    n2, lab2 = cv2.connectedComponents(inv, connectivity=4)
    edge = np.unique(np.concatenate([lab2[0], lab2[-1], lab2[:, 0], lab2[:, -1]]))
    holes = (lab2 > 0) & ~np.isin(lab2, edge)
    keep[holes] = 1
    span = float(np.linalg.norm(landmarks_px[MIDDLE_MCP] - landmarks_px[WRIST]))
    if keep.sum() > _MAX_AREA * span**2:
        raise InputError("photo background is not plain (white, black or one colour): "
                         "the cut-out is far larger than the hand")
    return keep


def touched_edges(mask: np.ndarray) -> dict[str, bool]:
    """Which photo edges the hand mask runs into (where its arm leaves the picture)."""
    return {
        "top": mask[0].mean() > _TOUCH_FRAC, "bottom": mask[-1].mean() > _TOUCH_FRAC,
        "left": mask[:, 0].mean() > _TOUCH_FRAC, "right": mask[:, -1].mean() > _TOUCH_FRAC,
    }


def load_cutout(path: Path, *, max_hand_px: float, extend_px: int) -> HandCutout:
    """Read, check (MediaPipe must see a hand), segment and crop the hand of `path`.

    The cutout is resampled (area filter) so wrist → middle MCP spans at most `max_hand_px`,
    the largest it is ever drawn, so per-frame warps only shrink a little; the arm is then
    extended by `extend_px` wherever it leaves the photo.
    """
    rgb, ann = read_photo(path)
    found = detect_landmarks(rgb)
    if found is None:
        raise InputError(f"no hand found in photo {path.name} (MediaPipe Hands)")
    lms, handedness = found
    tip_visible, source = True, "mediapipe"
    if ann is not None:
        lms = np.asarray(ann["landmarks_px"], dtype=np.float64)
        tip_visible, source = bool(ann.get("index_tip_visible", True)), "annotations.json"
        handedness = {"Left": 0, "Right": 1}.get(ann.get("handedness_mediapipe"), handedness)
    mask = segment(rgb, lms)
    edges = touched_edges(mask)
    ys, xs = np.nonzero(mask)
    span = float(np.linalg.norm(lms[MIDDLE_MCP] - lms[WRIST]))
    margin = int(0.15 * span) + 2
    x0, x1 = max(0, xs.min() - margin), min(rgb.shape[1], xs.max() + 1 + margin)
    y0, y1 = max(0, ys.min() - margin), min(rgb.shape[0], ys.max() + 1 + margin)
    crop, m = rgb[y0:y1, x0:x1], mask[y0:y1, x0:x1].astype(np.float32)
    lms = lms - (x0, y0)
    s = min(1.0, max_hand_px / span)
    size = (max(1, round(crop.shape[1] * s)), max(1, round(crop.shape[0] * s)))
    crop = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    m = cv2.resize(m, size, interpolation=cv2.INTER_AREA)
    lms = (lms + 0.5) * (size[0] / (x1 - x0), size[1] / (y1 - y0)) - 0.5
    pads = {e: (extend_px if edges[e] else 0) for e in edges}
    # Only extend from the edges the arm really touches, not the crop margins.
    pads = {e: p for e, p in pads.items() if p and _at_photo_edge(e, x0, x1, y0, y1, rgb.shape)}
    top, bottom = pads.get("top", 0), pads.get("bottom", 0)
    left, right = pads.get("left", 0), pads.get("right", 0)
    if top or bottom or left or right:
        crop = cv2.copyMakeBorder(crop, top, bottom, left, right, cv2.BORDER_REPLICATE)
        m = cv2.copyMakeBorder(m, top, bottom, left, right, cv2.BORDER_REPLICATE)
        lms = lms + (left, top)
    return HandCutout(path.name, np.ascontiguousarray(crop), np.ascontiguousarray(m),
                      lms, tip_visible, source, handedness)


def _at_photo_edge(edge: str, x0: int, x1: int, y0: int, y1: int, shape: tuple) -> bool:
    return {"top": y0 == 0, "bottom": y1 == shape[0], "left": x0 == 0,
            "right": x1 == shape[1]}[edge]
