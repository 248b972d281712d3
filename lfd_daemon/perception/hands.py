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


class HandDetector:
    def __init__(self, cfg: TrackingConfig, *, static_image_mode: bool = False) -> None:
        import mediapipe as mp

        self._hands = mp.solutions.hands.Hands(
            static_image_mode=static_image_mode,
            max_num_hands=cfg.max_num_hands,
            model_complexity=cfg.model_complexity,
            min_detection_confidence=cfg.min_detection_confidence,
            min_tracking_confidence=cfg.min_tracking_confidence,
        )

    def detect(self, rgb: np.ndarray) -> list[RawHand]:
        h, w = rgb.shape[:2]
        res = self._hands.process(np.ascontiguousarray(rgb))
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
        hands = det.detect(np.ascontiguousarray(bgr[..., ::-1]))
    if not hands:
        raise InputError(f"no hand found in tracking.hand_photo {path} (MediaPipe Hands)")
    return hand_template(max(hands, key=lambda h: h.score).px, cfg.hand_size_m)
