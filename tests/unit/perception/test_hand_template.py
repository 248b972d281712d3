"""Monocular depth from the person's hand template (`[tracking] hand_photo`)."""

import numpy as np
import pytest

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.landmarks import INDEX_TIP, MIDDLE_MCP, WRIST
from lfd_daemon.perception.monocular import hand_template, monocular_landmarks, template_depth

K = Intrinsics(300.0, 300.0, 212.0, 120.0, 424, 240)
SIZE = 0.085


def _photo_hand(rng: np.random.Generator) -> np.ndarray:
    """Landmark pixels of an open hand in a big photo (fingers up, some irregularity)."""
    pts = [(0.0, 300.0)]
    for f, x in enumerate((-160.0, -80.0, 0.0, 80.0, 160.0)):
        for j in range(4):
            y = -90.0 * j + (60.0 if f == 0 else 0.0)  # the thumb starts lower
            pts.append((x * (1 + 0.3 * j) if f == 0 else x, y))
    return np.array(pts) + 600.0 + rng.normal(0, 4.0, (21, 2))


def _seen(photo_px: np.ndarray, z: float, roll: float, centre_px, mirror: bool = False):
    """The same hand drawn flat, facing the camera, at depth z: landmark pixels."""
    tm = hand_template(photo_px, SIZE)
    if mirror:
        tm = tm * (-1.0, 1.0)
    c, s = np.cos(roll), np.sin(roll)
    m = tm @ np.array([[c, -s], [s, c]]).T
    return m * K.fx / z + centre_px


def test_template_is_metric_and_centred():
    tm = hand_template(_photo_hand(np.random.default_rng(0)), SIZE)
    assert np.linalg.norm(tm[MIDDLE_MCP] - tm[WRIST]) == pytest.approx(SIZE)
    np.testing.assert_allclose(tm.mean(0), 0.0, atol=1e-12)


@pytest.mark.parametrize(("z", "roll", "mirror"), [(0.45, 0.0, False), (0.85, 0.6, False),
                                                   (0.6, -2.5, True)])
def test_depth_is_recovered_at_any_roll_and_either_side_of_the_hand(z, roll, mirror):
    photo = _photo_hand(np.random.default_rng(1))
    px = _seen(photo, z, roll, (200.0, 110.0), mirror)
    a, b = (px[:, 0] - K.cx) / K.fx, (px[:, 1] - K.cy) / K.fy
    assert template_depth(a, b, hand_template(photo, SIZE)) == pytest.approx(z, rel=1e-9)


def test_a_wrist_slid_down_the_forearm_does_not_change_the_depth():
    """MediaPipe's tracked wrist sits up to 13 % of the span lower than its static one."""
    photo = _photo_hand(np.random.default_rng(2))
    px = _seen(photo, 0.65, 0.2, (212.0, 120.0))
    px[WRIST] += 0.13 * (px[WRIST] - px[MIDDLE_MCP])
    a, b = (px[:, 0] - K.cx) / K.fx, (px[:, 1] - K.cy) / K.fy
    assert template_depth(a, b, hand_template(photo, SIZE)) == pytest.approx(0.65, rel=1e-9)
    span_z = SIZE / np.hypot(a[MIDDLE_MCP] - a[WRIST], b[MIDDLE_MCP] - b[WRIST])
    assert span_z < 0.59  # what the wrist span alone would say


def test_one_curled_finger_is_dropped():
    photo = _photo_hand(np.random.default_rng(3))
    px = _seen(photo, 0.55, 0.0, (212.0, 120.0))
    px[INDEX_TIP - 2:INDEX_TIP + 1] = px[INDEX_TIP - 3] + (0.0, 3.0)  # index curled onto its MCP
    a, b = (px[:, 0] - K.cx) / K.fx, (px[:, 1] - K.cy) / K.fy
    assert template_depth(a, b, hand_template(photo, SIZE)) == pytest.approx(0.55, rel=0.02)


def test_monocular_landmarks_use_the_template_and_their_own_pixels():
    photo = _photo_hand(np.random.default_rng(4))
    px = _seen(photo, 0.7, 0.3, (150.0, 90.0))
    world = np.zeros((21, 3))  # a useless world hand: the template decides
    xyz = monocular_landmarks(px, world, K, SIZE, hand_template(photo, SIZE))
    np.testing.assert_allclose(xyz[:, 2], 0.7, rtol=1e-9)
    np.testing.assert_allclose(K.fx * xyz[:, 0] / xyz[:, 2] + K.cx, px[:, 0], atol=1e-9)
    np.testing.assert_allclose(K.fy * xyz[:, 1] / xyz[:, 2] + K.cy, px[:, 1], atol=1e-9)
