"""MediaPipe Pose (legacy `mediapipe.solutions.pose` of 0.10.21) → the chosen hand as a `RawHand`.

The wheel ships the full landmark model only (`pose_landmark_full.tflite`), so Pose runs
at model_complexity 1 whatever `[tracking] model_complexity` says for Hands (another value
would download a model). One person, one hand: the palm of `[tracking] hand` (body.py).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lfd_daemon.config import TrackingConfig
from lfd_daemon.errors import InputError
from lfd_daemon.perception.body import (
    HAND_POINTS,
    N_BODY,
    Body,
    hand_seen,
    palm_landmarks,
    pose_side,
)
from lfd_daemon.perception.observe import RawHand

POSE_MODEL_COMPLEXITY = 1  # the bundled full model
POSE_POINTS = ("palm", "wrist")  # tracked points Pose can give: it sees no finger


class Detector(Protocol):
    def detect(self, rgb: np.ndarray) -> list[RawHand]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Detector: ...

    def __exit__(self, *exc: object) -> None: ...


class PoseDetector:
    def __init__(self, cfg: TrackingConfig, *, static_image_mode: bool = False) -> None:
        from lfd_daemon.perception.mediapipe_solutions import solutions

        if cfg.point not in POSE_POINTS:
            raise InputError(f'[tracking] model = "pose" tracks the palm or the wrist, not '
                             f'point = "{cfg.point}" (Pose has no finger landmarks)')
        self.side = pose_side(cfg.hand, cfg.mirrored)
        self._min_visibility = cfg.min_visibility
        self._pose = solutions().pose.Pose(
            static_image_mode=static_image_mode,
            model_complexity=POSE_MODEL_COMPLEXITY,
            min_detection_confidence=cfg.min_detection_confidence,
            min_tracking_confidence=cfg.min_tracking_confidence,
        )

    def detect_body(self, rgb: np.ndarray) -> Body | None:
        h, w = rgb.shape[:2]
        res = self._pose.process(np.ascontiguousarray(rgb))
        if res.pose_landmarks is None:
            return None
        lms = res.pose_landmarks.landmark
        px = np.array([(p.x * w, p.y * h) for p in lms])
        vis = np.array([p.visibility for p in lms])
        wl = res.pose_world_landmarks
        world = (np.array([(p.x, p.y, p.z) for p in wl.landmark]) if wl is not None
                 else np.full((N_BODY, 3), np.nan))
        return Body(px, world, vis)

    def detect(self, rgb: np.ndarray) -> list[RawHand]:
        """The chosen hand, or nothing when the body is not found or the hand's wrist, index
        or pinky is less visible than `[tracking] min_visibility`."""
        body = self.detect_body(rgb)
        if body is None or not hand_seen(body, self.side, self._min_visibility):
            return []
        idx = list(HAND_POINTS[self.side])
        # MediaPipe Hands' label convention (it assumes a mirrored image): "Left" (0) is a
        # hand that looks like a right hand
        label = 0 if self.side == "right" else 1
        return [RawHand(palm_landmarks(body.px[idx]), palm_landmarks(body.world[idx]),
                        float(body.visibility[idx].min()), label, body)]

    def close(self) -> None:
        self._pose.close()

    def __enter__(self) -> PoseDetector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_detector(cfg: TrackingConfig, *, static_image_mode: bool = False) -> Detector:
    """The tracker `[tracking] model` names; use it as a context manager."""
    if cfg.model == "pose":
        return PoseDetector(cfg, static_image_mode=static_image_mode)
    from lfd_daemon.perception.hands import HandDetector

    return HandDetector(cfg, static_image_mode=static_image_mode)


def warm_up(detector: Detector, width: int, height: int) -> None:
    """One black frame of the stream's size through the model. Its first call sets the
    model up (50-70 ms on top of a frame's time), which would otherwise delay the first live
    frame and the ones queued behind it. A black frame holds no hand, so no track carries
    over to the first real frame."""
    detector.detect(np.zeros((height, width, 3), np.uint8))
