"""`synth --pinch`: the pinched landmarks, the photo warp that follows them, the schedule."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfd_daemon.synth.photo import HandCutout
from lfd_daemon.synth.pinch import (
    CLOSED_GAP,
    INDEX,
    MOVING,
    STILL,
    THUMB,
    PinchSchedule,
    pinch_warp,
    pinched_landmarks,
    sample_schedule,
)

# a schematic open hand, fingers up, thumb out to the left (cut-out pixels)
LM = np.array([
    (150, 280), (115, 255), (90, 225), (70, 200), (55, 180),  # wrist, thumb
    (120, 170), (115, 125), (112, 95), (110, 70),  # index
    (150, 165), (150, 115), (150, 85), (150, 60),  # middle
    (178, 170), (182, 125), (184, 97), (186, 75),  # ring
    (203, 182), (210, 148), (214, 127), (217, 108),  # pinky
], float)
THUMB_RGB, INDEX_RGB, SKIN = (220, 40, 40), (40, 200, 40), (200, 160, 130)


def _cutout() -> HandCutout:
    rgb = np.zeros((320, 300, 3), np.uint8)
    mask = np.zeros((320, 300), np.uint8)
    palm = LM[[0, 1, 5, 9, 13, 17]].astype(np.int32)
    for img, col in ((rgb, SKIN), (mask, 1)):
        cv2.fillPoly(img, [palm], col)
    for bones, col in ((STILL, SKIN), (THUMB, THUMB_RGB), (INDEX, INDEX_RGB)):
        for a, b in bones:
            if (a, b) in ((0, 1), (0, 5), (0, 9), (0, 13), (0, 17), (5, 9), (9, 13), (13, 17)):
                continue
            p, q = tuple(LM[a].astype(int)), tuple(LM[b].astype(int))
            cv2.line(rgb, p, q, col, 16)
            cv2.line(mask, p, q, 1, 16)
    return HandCutout("schematic", rgb, mask.astype(np.float32), LM.copy(), True, "test")


def test_open_is_the_photo_and_only_thumb_and_index_move():
    hand_px = float(np.linalg.norm(LM[9] - LM[0]))
    assert np.array_equal(pinched_landmarks(LM, 1.0, hand_px), LM)
    closed = pinched_landmarks(LM, 0.0, hand_px)
    moved = np.flatnonzero(np.any(np.abs(closed - LM) > 1e-9, axis=1))
    assert set(moved) == {2, 3, 4, 6, 7, 8}
    assert np.linalg.norm(closed[1] - LM[1]) == 0.0 and np.linalg.norm(closed[5] - LM[5]) == 0.0
    # the index only shortens (flexion seen from the front) and turns a little
    assert np.linalg.norm(closed[8] - closed[5]) < np.linalg.norm(LM[8] - LM[5])
    gaps = [np.linalg.norm(np.subtract(*pinched_landmarks(LM, s, hand_px)[[4, 8]]))
            for s in np.linspace(1.0, 0.0, 11)]
    assert np.all(np.diff(gaps) < 0)  # closing closes
    assert gaps[-1] >= CLOSED_GAP * hand_px - 1e-9  # the tips stop short of each other


def test_warp_moves_the_thumb_and_index_pixels_with_their_landmarks():
    cut = _cutout()
    warp = pinch_warp(cut)
    assert warp.at(1.0) is cut
    w = np.concatenate([warp.weights, warp.still[None]])
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-5)  # a partition of each pixel
    assert len(warp.weights) == len(MOVING)
    shut = warp.at(0.0)
    assert shut.rgb.shape == cut.rgb.shape and 0.0 <= shut.alpha.min() <= shut.alpha.max() <= 1.0
    x0, y0, x1, y1 = warp.box
    outside = np.ones(cut.alpha.shape, bool)
    outside[y0:y1, x0:x1] = False
    assert np.array_equal(shut.rgb[outside], cut.rgb[outside])  # nothing else changes
    lm = shut.landmarks_px
    for i, col in ((3, THUMB_RGB), (4, THUMB_RGB), (7, INDEX_RGB)):
        u, v = np.rint(lm[i]).astype(int)
        assert shut.alpha[v, u] > 0.9 and np.abs(shut.rgb[v, u].astype(int) - col).max() < 40
    u, v = np.rint(LM[4]).astype(int)  # where the thumb tip was: background now
    assert shut.alpha[v, u] < 0.1
    u, v = np.rint(LM[8]).astype(int)
    assert shut.alpha[v, u] < 0.1
    u, v = np.rint(LM[12]).astype(int)  # the middle finger stays
    assert shut.alpha[v, u] == cut.alpha[v, u] == 1.0


def test_schedule_closes_by_the_grasp_and_opens_after_the_release():
    rng = np.random.default_rng(5)
    sch = sample_schedule([(0.6, 1.8)], (1.9,), (4.5,), rng)
    s = sch.openness(np.array([0.0, 0.6, 1.9, 3.0, 4.5, 5.1, 6.0]))
    np.testing.assert_allclose(s[[0, 1, 5, 6]], 1.0)
    np.testing.assert_allclose(s[[2, 3, 4]], 0.0)
    pre = sch.openness(np.array([1.2, 1.45]))
    assert np.all((pre >= 0.4) & (pre <= 0.7))  # half-closed while reaching
    t = np.linspace(0.0, 6.0, 601)
    assert np.max(np.abs(np.diff(sch.openness(t)))) < 0.05  # smooth: min-jerk moves
    assert PinchSchedule(((0.0, 1.0), (1.0, 0.0))).openness(np.array([0.5]))[0] == \
        pytest.approx(0.5)
