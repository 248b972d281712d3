"""The hand size MediaPipe's landmarks imply, measured against depth (for colour-only use)."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.config import Config
from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.observe import RawHand
from lfd_daemon.session.track import HandTrack

K = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)


def test_hand_size_seen_is_depth_times_the_apparent_span():
    rng = np.random.default_rng(0)
    z = 0.7
    px = np.column_stack([np.full(21, 320.0), np.linspace(330.0, 200.0, 21)])
    px[:, 0] += rng.normal(0, 3, 21)
    px[9] = [320.0, 270.0]  # 60 px above the wrist (px[0] at v = 330)
    depth = np.full((K.height, K.width), 1.8, np.float32)
    depth[190:340, 290:350] = z  # the hand, flat, facing the camera
    world = rng.normal(0, 0.03, (21, 3))  # MediaPipe's world hand, inconsistent with the pixels
    track = HandTrack(Config())
    assert np.isnan(track.hand_size_seen_m)
    for i in range(5):
        track.step(i, i / 30, [RawHand(px, world, 0.9, 1)], depth, K)
    span = np.linalg.norm(px[9] - px[0]) / K.fx
    assert track.hand_size_seen_m == pytest.approx(z * span, rel=0.01)
    track.step(5, 5 / 30, [RawHand(px, world, 0.9, 1)], None, K)  # colour only: unchanged
    assert track.hand_size_seen_m == pytest.approx(z * span, rel=0.01)
