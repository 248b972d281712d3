"""`[tracking] hand_photo`: the person's hand template from a real photo (MediaPipe)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from lfd_daemon.config import TrackingConfig
from lfd_daemon.perception.hands import HandDetector, load_hand_template, photo_landmarks
from lfd_daemon.perception.landmarks import MIDDLE_MCP, WRIST

PHOTOS = ["11k_f_dorsal_open.jpg", "11k_m_palmar_open.jpg"]


@pytest.mark.parametrize("name", PHOTOS)
def test_photo_landmarks_land_on_the_annotated_hand(shared, name, figures):
    """The median over turned and mirrored copies is mapped back onto the photo itself."""
    ann = json.loads((shared / "photos" / "annotations.json").read_text())["photos"][name]
    bgr = cv2.imread(str(shared / "photos" / name))
    if ann["rotate_180_for_upright"]:
        bgr = cv2.rotate(bgr, cv2.ROTATE_180)
    with HandDetector(TrackingConfig(), static_image_mode=True) as det:
        px = photo_landmarks(det, np.ascontiguousarray(bgr[..., ::-1]))
    ref = np.asarray(ann["landmarks_px"])
    span = np.linalg.norm(ref[MIDDLE_MCP] - ref[WRIST])
    off = np.linalg.norm(px - ref, axis=1) / span
    figures.record(f"{name} landmarks off the annotation, max", off.max() * 100, "% of span",
                   "<= 6")
    assert off.max() <= 0.06


def test_template_has_the_configured_hand_size(shared):
    cfg = TrackingConfig(hand_size_m=0.09, hand_photo=str(shared / "photos" / PHOTOS[0]))
    tm = load_hand_template(cfg)
    assert tm.shape == (21, 2)
    assert np.linalg.norm(tm[MIDDLE_MCP] - tm[WRIST]) == pytest.approx(0.09)
