"""Pure parts of the sources: depth-to-colour alignment and colour/depth pairing."""

from __future__ import annotations

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.sources.align import align_depth_to_color, needs_alignment
from lfd_daemon.sources.realsense import _Pairer


def test_alignment_of_a_plane_across_intrinsics_and_baseline():
    kd = Intrinsics(200.0, 200.0, 159.5, 119.5, 320, 240)
    kc = Intrinsics(400.0, 400.0, 319.5, 239.5, 640, 480)
    R, t = np.eye(3), np.array([0.015, 0.0, 0.0])  # 15 mm baseline, as a D435's RGB offset
    depth = np.full((240, 320), 1.0, np.float32)
    depth[100:140, 140:180] = 0.5  # a box in front
    assert needs_alignment(kd, kc, R, t) and not needs_alignment(kc, kc, R, 0 * t)
    out = align_depth_to_color(depth, kd, kc, R, t)
    assert out.shape == (480, 640)
    # the box's centre (depth pixel 160,120 at 0.5 m) lands at u = 400*(x+t)/z + cx
    x = (160 - kd.cx) / kd.fx * 0.5
    u = int(round(kc.fx * (x + 0.015) / 0.5 + kc.cx))
    assert out[240, u] == np.float32(0.5)
    assert np.isclose(np.median(out[out > 0]), 1.0)


def test_pairer_drops_repeats_and_pairs_nearest_within_half_period():
    p = _Pairer(half_period_ms=33.3, has_depth=True)
    img = np.zeros((2, 2, 3), np.uint8)
    p.add_color(0, 0.0, img, "bgr")
    assert list(p.ready()) == []  # waits for a depth at or after it
    p.add_depth(1.0, "d0")
    p.add_color(0, 0.0, img, "bgr")  # a repeated frameset
    p.add_color(1, 66.7, img, "bgr")
    p.add_depth(140.0, "d2")  # depth of frame 1 went missing
    out = list(p.ready())
    assert [(ts, d) for ts, _, _, d in out] == [(0.0, "d0"), (66.7, None)]
    p.add_color(2, 133.3, img, "bgr")
    assert [d for *_, d in p.ready(flush=True)] == ["d2"]
