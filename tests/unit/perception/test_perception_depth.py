"""Depth at the hand surface, monocular metric 3-D and the depth-source fallbacks."""

import numpy as np
import pytest

from lfd_daemon.config import KalmanConfig, TrackingConfig
from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.depth import deproject, landmark_depths
from lfd_daemon.perception.landmarks import INDEX_TIP, MIDDLE_MCP, WRIST, point_weights
from lfd_daemon.perception.monocular import monocular_landmarks
from lfd_daemon.perception.observe import ObservationBuilder, RawHand

K = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)


def _hand_world(rng: np.random.Generator) -> np.ndarray:
    """A plausible flat open hand (m), centred, fingers up (−y), with some z relief."""
    pts = [(0.0, 0.04, 0.0)]
    for f, x in enumerate((-0.04, -0.02, 0.0, 0.02, 0.04)):
        for j in range(4):
            y = 0.0 - 0.022 * j - (0.0 if f else -0.01)
            pts.append((x * (1 + 0.3 * j) if f == 0 else x, y, 0.004 * j))
    w = np.array(pts)
    return w - w.mean(0) + rng.normal(0, 0.001, w.shape)


def _scene(world: np.ndarray, T: np.ndarray, z_bg: float = 2.0):
    xyz = world + T
    px = np.stack([K.fx * xyz[:, 0] / xyz[:, 2] + K.cx, K.fy * xyz[:, 1] / xyz[:, 2] + K.cy], -1)
    depth = np.full((K.height, K.width), z_bg, np.float32)
    for p, z in zip(px, xyz[:, 2], strict=True):  # the hand: discs around every landmark
        u, v = np.rint(p).astype(int)
        depth[max(v - 6, 0):v + 7, max(u - 6, 0):u + 7] = z
    return xyz, px, depth


def test_tip_on_silhouette_reads_the_hand_not_the_background():
    depth = np.full((480, 640), 2.0, np.float32)
    depth[200:300, 300:340] = 0.8  # a finger, tip at its top edge (v = 200)
    px = np.tile([[320.0, 260.0]], (21, 1))
    px[INDEX_TIP] = [320.0, 200.0]  # on the silhouette
    px[INDEX_TIP - 1] = [320.0, 230.0]  # DIP inside the finger
    z, z_hand = landmark_depths(depth, px)
    assert z_hand == pytest.approx(0.8, abs=1e-6)
    assert z[INDEX_TIP] == pytest.approx(0.8, abs=1e-6)


def test_landmark_on_background_is_dropped_and_holes_are_ignored():
    rng = np.random.default_rng(0)
    xyz, px, depth = _scene(_hand_world(rng), np.array([0.0, 0.0, 0.6]))
    depth[rng.random(depth.shape) < 0.3] = 0.0  # 30 % holes
    px_bad = px.copy()
    px_bad[20] = [10.0, 10.0]  # a landmark whose pixel is far on the background
    z, z_hand = landmark_depths(depth, px_bad)
    assert np.isnan(z[20])
    assert np.nanmax(np.abs(z - xyz[:, 2])[:20]) < 0.01


def test_deproject_inverts_projection():
    rng = np.random.default_rng(1)
    p = rng.uniform([-0.3, -0.2, 0.4], [0.3, 0.2, 1.5], (50, 3))
    px = np.stack([K.fx * p[:, 0] / p[:, 2] + K.cx, K.fy * p[:, 1] / p[:, 2] + K.cy], -1)
    np.testing.assert_allclose(deproject(px, p[:, 2], K), p, atol=1e-12)


@pytest.mark.parametrize("T", [(0.0, 0.0, 0.5), (0.15, -0.1, 0.8), (-0.2, 0.1, 1.2)])
def test_monocular_recovers_position_when_hand_size_is_right(T):
    rng = np.random.default_rng(2)
    world = _hand_world(rng)
    xyz, px, _ = _scene(world, np.array(T))
    size = np.linalg.norm(world[MIDDLE_MCP] - world[WRIST])
    est = monocular_landmarks(px, world * 1.3, K, hand_size_m=size)  # MediaPipe's scale is off
    assert np.abs(est - xyz).max() < 1e-9


def _builder():
    return ObservationBuilder(TrackingConfig(), KalmanConfig(), point_weights("index_tip"))


def test_fallbacks_depth_then_other_landmarks_then_monocular():
    rng = np.random.default_rng(3)
    world = _hand_world(rng)
    xyz, px, depth = _scene(world, np.array([0.05, 0.0, 0.7]))
    hand = RawHand(px, world, 0.9, 1)
    b = _builder()
    o = b.build(0, 0.0, [hand], depth, K)
    assert o.depth_source == "depth"
    assert np.linalg.norm(o.xyz[INDEX_TIP] - xyz[INDEX_TIP]) < 0.005
    # fingertip depth missing, hand still seen: depth from the others plus the last offset
    d2 = depth.copy()
    u, v = np.rint(px[INDEX_TIP]).astype(int)
    d2[v - 15:v + 16, u - 15:u + 16] = 0.0
    o = b.build(1, 0.033, [hand], d2, K)
    assert o.depth_source == "other-landmarks"
    assert np.linalg.norm(o.xyz[INDEX_TIP] - xyz[INDEX_TIP]) < 0.005
    assert o.meas_std[INDEX_TIP, 2] > KalmanConfig().meas_std_m * 0.7**2
    # no depth at all: monocular, rescaled by the ratio seen while depth was there
    o = b.build(2, 0.066, [hand], np.zeros_like(depth), K)
    assert o.depth_source == "monocular"
    assert np.linalg.norm(o.xyz[INDEX_TIP] - xyz[INDEX_TIP]) < 0.02


def test_whole_hand_depth_jump_is_treated_as_misregistration():
    rng = np.random.default_rng(4)
    world = _hand_world(rng)
    xyz, px, depth = _scene(world, np.array([0.0, 0.0, 0.6]))
    hand = RawHand(px, world, 0.9, 1)
    b = _builder()
    b.build(0, 0.0, [hand], depth, K)
    shifted = np.roll(depth, 60, axis=1)  # colour and depth out of register
    shifted[depth < 1.0] = 1.1  # the hand's pixels now show a table at 1.1 m
    o = b.build(1, 0.033, [hand], shifted, K)
    assert o.depth_source == "monocular"
    assert abs(o.xyz[INDEX_TIP, 2] - xyz[INDEX_TIP, 2]) < 0.03


def test_no_hand_gives_nan_and_source_none():
    o = _builder().build(0, 0.0, [], None, K)
    assert not o.detected and o.depth_source == "none" and np.isnan(o.xyz).all()


def test_second_hand_does_not_steal_the_track():
    rng = np.random.default_rng(5)
    world = _hand_world(rng)
    _, px_a, _ = _scene(world, np.array([-0.15, 0.0, 0.7]))
    _, px_b, _ = _scene(world, np.array([0.15, 0.0, 0.7]))
    a, b_hand = RawHand(px_a, world, 0.8, 1), RawHand(px_b, world, 0.95, 0)
    b = _builder()
    first = b.build(0, 0.0, [a], None, K)
    second = b.build(1, 0.033, [b_hand, a], None, K)  # the other hand is more confident
    assert np.allclose(second.px, first.px)
