"""MediaPipe Hands (legacy `mediapipe.solutions.hands` of 0.10.21) → `RawHand`s.

The legacy API stamps frames with a synthetic 33 ms step, so times stay with the caller.
MediaPipe wants RGB: frames say their colour order and we convert only when needed.
"""

from __future__ import annotations

import cv2
import numpy as np

from lfd_daemon.config import TrackingConfig, expand
from lfd_daemon.errors import InputError
from lfd_daemon.perception.monocular import hand_template
from lfd_daemon.perception.observe import RawHand

PHOTO_ANGLES_DEG = (-20.0, -10.0, 0.0, 10.0, 20.0)


def contiguous_rgb(rgb: np.ndarray) -> np.ndarray:
    """`rgb` as the C-contiguous array MediaPipe needs. A BGR frame's channel-reversed view is
    swapped by OpenCV (0.02 ms at 424×240) instead of numpy's strided copy (0.6 ms, holding
    the GIL the other stages need)."""
    if rgb.flags.c_contiguous:
        return rgb
    bgr = rgb[..., ::-1]
    if rgb.ndim == 3 and rgb.shape[2] == 3 and bgr.flags.c_contiguous:
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(rgb)


class HandDetector:
    def __init__(self, cfg: TrackingConfig, *, static_image_mode: bool = False) -> None:
        from lfd_daemon.perception.mediapipe_solutions import solutions

        self._hands = solutions().hands.Hands(
            static_image_mode=static_image_mode,
            max_num_hands=cfg.max_num_hands,
            model_complexity=cfg.model_complexity,
            min_detection_confidence=cfg.min_detection_confidence,
            min_tracking_confidence=cfg.min_tracking_confidence,
        )

    def detect(self, rgb: np.ndarray) -> list[RawHand]:
        h, w = rgb.shape[:2]
        res = self._hands.process(contiguous_rgb(rgb))
        if not res.multi_hand_landmarks:
            return []
        out = []
        worlds = res.multi_hand_world_landmarks or [None] * len(res.multi_hand_landmarks)
        for lms, wl, hd in zip(res.multi_hand_landmarks, worlds, res.multi_handedness,
                               strict=False):
            px = np.array([(p.x * w, p.y * h) for p in lms.landmark])
            world = (np.array([(p.x, p.y, p.z) for p in wl.landmark]) if wl is not None
                     else np.full((21, 3), np.nan))
            c = hd.classification[0]
            out.append(RawHand(px, world, float(c.score), 1 if c.label == "Right" else 0))
        return out

    def close(self) -> None:
        self._hands.close()

    def __enter__(self) -> HandDetector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def load_hand_template(cfg: TrackingConfig) -> np.ndarray | None:
    """The metric landmark template of `[tracking] hand_photo` (None when unset): MediaPipe
    in static-image mode on the photo, scaled to `hand_size_m`."""
    if not cfg.hand_photo:
        return None
    path = expand(cfg.hand_photo)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if bgr is None:
        raise InputError(f"cannot read tracking.hand_photo {path} (missing or not an image)")
    with HandDetector(cfg, static_image_mode=True) as det:
        px = photo_landmarks(det, np.ascontiguousarray(bgr[..., ::-1]))
    if px is None:
        raise InputError(f"no hand found in tracking.hand_photo {path} (MediaPipe Hands)")
    return hand_template(px, cfg.hand_size_m)


def photo_landmarks(det: HandDetector, rgb: np.ndarray) -> np.ndarray | None:
    """(21, 2) landmarks of the hand in a still photo: the per-landmark median over the photo
    turned by `PHOTO_ANGLES_DEG` and mirrored. One static detection puts the wrist anywhere
    within ±5 % of the wrist → middle-MCP span; the median of ten is steadier (video-path
    medians 11-23 mm over five webcam close-ups, against 4-34 mm from one; DECISIONS.md)."""
    h, w = rgb.shape[:2]
    found = []
    for mirror in (False, True):
        img = rgb[:, ::-1] if mirror else rgb
        for angle in PHOTO_ANGLES_DEG:
            M = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle, 1.0)
            c, s = abs(M[0, 0]), abs(M[0, 1])
            size = (int(np.ceil(w * c + h * s)), int(np.ceil(w * s + h * c)))
            M[:, 2] += ((size[0] - w) / 2, (size[1] - h) / 2)
            turned = cv2.warpAffine(img, M, size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_REPLICATE)
            hands = det.detect(turned)
            if not hands:
                continue
            px = max(hands, key=lambda hd: hd.score).px - 0.5  # OpenCV's pixel-centre coordinates
            back = (px - M[:, 2]) @ np.linalg.inv(M[:, :2]).T
            if mirror:
                back[:, 0] = w - 1 - back[:, 0]
            found.append(back + 0.5)
    return np.median(found, axis=0) if found else None
