"""The hand frame from the palm landmarks: rotations recovered, robust to curled fingers,
missing and misread landmarks, and handedness latched so a flickering label cannot flip it."""

from __future__ import annotations

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.config import OrientationConfig
from lfd_daemon.filtering.rotation import HandOrientation
from lfd_daemon.perception.orientation import (
    PALM,
    TEMPLATE_LEFT,
    TEMPLATE_RIGHT,
    HandednessLatch,
    hand_frames,
    is_right_hand,
)

RNG = np.random.default_rng(7)
N = 400
SPAN_M = 0.085


def _hands(palm: np.ndarray, q: np.ndarray, noise_m: float = 0.0) -> np.ndarray:
    """(N, 21, 3): `palm` (5, 3; span units) turned by q, 60 cm ahead; fingers elsewhere."""
    xyz = RNG.normal(0.0, 0.05, (len(q), 21, 3)) + np.array([0.0, 0.0, 0.6])
    xyz[:, PALM] = (np.einsum("nij,kj->nki", qt.to_matrix(q), SPAN_M * palm)
                    + np.array([0.03, -0.02, 0.6]) + RNG.normal(0.0, noise_m, (len(q), 5, 3)))
    return xyz


def _deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(qt.angle(a, b))


def test_recovers_rotations_of_either_hand_and_is_equivariant() -> None:
    q = qt.exp(RNG.normal(size=(N, 3)))
    assert _deg(hand_frames(_hands(TEMPLATE_RIGHT, q), True), q).max() < 1e-6
    assert _deg(hand_frames(_hands(TEMPLATE_LEFT, q), False), q).max() < 1e-6
    # Another person's palm: the frame is off by one constant rotation, the same in any pose.
    person = TEMPLATE_RIGHT + RNG.normal(0.0, 0.05, TEMPLATE_RIGHT.shape)
    person[0] = 0.0
    own = hand_frames(SPAN_M * person[None][:, [0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0,
                                                    0, 4, 0, 0, 0]], True)[0]
    got = hand_frames(_hands(person, q), True)
    assert _deg(got, qt.mul(q, own)).max() < 1e-6


def test_anatomical_axes_of_a_right_palm_facing_the_camera() -> None:
    """Fingers up (−y in C), palm towards the camera, thumb on the image's right (+x)."""
    xyz = np.full((1, 21, 3), np.nan)
    xyz[0, PALM] = np.column_stack([-TEMPLATE_RIGHT[:, 1], -TEMPLATE_RIGHT[:, 0],
                                    np.zeros(5)]) * SPAN_M + [0.0, 0.0, 0.5]
    R = qt.to_matrix(hand_frames(xyz, True))[0]
    assert np.allclose(R[:, 0], [0, -1, 0], atol=1e-9)  # x distal
    assert np.allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # z out of the palm, at the camera
    assert np.isnan(hand_frames(xyz, False)).sum() == 0
    assert _deg(hand_frames(xyz, False), hand_frames(xyz, True))[0] > 170  # why it matters


def test_curled_fingers_do_not_move_the_frame() -> None:
    q = qt.exp(RNG.normal(size=(N, 3)))
    xyz = _hands(TEMPLATE_RIGHT, q, 0.002)
    curled = xyz.copy()
    curled[:, [6, 7, 8, 10, 11, 12, 2, 3, 4]] += RNG.normal(0.0, 0.04, (N, 9, 3))
    assert np.array_equal(hand_frames(curled, True), hand_frames(xyz, True))


def test_a_missing_or_misread_mcp_costs_a_few_degrees() -> None:
    q = qt.exp(RNG.normal(size=(N, 3)))
    xyz = _hands(TEMPLATE_RIGHT, q, 0.001)
    base = _deg(hand_frames(xyz, True), q)
    assert np.median(base) < 2.5
    for lm in (5, 9, 13, 17):
        gone = xyz.copy()
        gone[:, lm] = np.nan
        e = _deg(hand_frames(gone, True), q)
        assert np.isfinite(e).all() and np.median(e) < 3.5 and np.percentile(e, 95) < 8, lm
        bad = xyz.copy()
        bad[:, lm, 2] += 0.04  # a depth misread by 4 cm
        e = _deg(hand_frames(bad, True), q)
        assert np.isfinite(e).all() and np.median(e) < 3.5 and np.percentile(e, 95) < 12, lm


def test_no_frame_without_the_wrist_or_from_a_line() -> None:
    xyz = _hands(TEMPLATE_RIGHT, qt.exp(RNG.normal(size=(10, 3))))
    xyz[:, 0] = np.nan
    assert np.isnan(hand_frames(xyz, True)).all()
    line = np.full((1, 21, 3), np.nan)
    line[0, PALM] = np.outer(np.arange(5), [0.02, 0.0, 0.0]) + [0.0, 0.0, 0.5]
    assert np.isnan(hand_frames(line, True)).all()
    two = _hands(TEMPLATE_RIGHT, qt.exp(RNG.normal(size=(10, 3))))
    two[:, [5, 13, 17]] = np.nan
    assert np.isnan(hand_frames(two, True)).all()


def test_latch_keeps_the_first_label_of_a_track() -> None:
    latch = HandednessLatch()
    assert latch.update(-1) is True and latch.right is None
    assert latch.update(1) is False
    assert [latch.update(v) for v in (0, 0, 1)] == [False, False, False]
    assert latch.disagreements == 2
    latch.reset()
    assert latch.update(0) is is_right_hand(0) is True


def test_a_flickering_label_never_flips_the_filtered_frame() -> None:
    t = np.arange(300) / 30.0
    q = qt.exp(np.stack([0.3 * np.sin(t), 0.2 * np.cos(0.7 * t), 0.8 * np.sin(0.5 * t)], 1))
    xyz = _hands(TEMPLATE_RIGHT, q, 0.002)
    labels = np.where(RNG.random(len(t)) < 0.3, 1, 0)
    labels[0] = 0
    stage = HandOrientation(OrientationConfig())
    out = np.array([stage.step(ti, x, int(lb)).quat_wxyz for ti, x, lb in zip(t, xyz, labels,
                                                                               strict=True)])
    e = _deg(out, q)
    assert e.max() < 10 and np.median(e) < 2.5
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0.9)  # continuous, no sign jumps
    assert stage.latch.disagreements == labels.sum()
