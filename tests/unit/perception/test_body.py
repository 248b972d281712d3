"""A hand from MediaPipe Pose's body: palm landmarks, sides, colour-only depth from the body."""

import numpy as np
import pytest

from lfd_daemon.config import KalmanConfig, TrackingConfig
from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.body import (
    HAND_POINTS,
    L_SHOULDER,
    PALM_DERIVED,
    R_SHOULDER,
    Body,
    body_depths,
    hand_seen,
    palm_landmarks,
    pose_side,
)
from lfd_daemon.perception.landmarks import point_weights
from lfd_daemon.perception.observe import ObservationBuilder, RawHand
from lfd_daemon.perception.orientation import PALM, TEMPLATE_RIGHT

K = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)


def _body(rng: np.random.Generator) -> np.ndarray:
    """33 points of a generic upright body (m, hip-centred, MediaPipe's size), some relief."""
    w = rng.uniform([-0.25, -0.7, -0.15], [0.25, 0.6, 0.15], (33, 3))
    w[L_SHOULDER], w[R_SHOULDER] = (0.17, -0.5, 0.0), (-0.17, -0.5, 0.02)
    return w


def _project(xyz: np.ndarray) -> np.ndarray:
    return np.stack([K.fx * xyz[:, 0] / xyz[:, 2] + K.cx, K.fy * xyz[:, 1] / xyz[:, 2] + K.cy], -1)


def test_palm_from_three_points_is_the_generic_palm_under_any_affine_map():
    rng = np.random.default_rng(0)
    for dim in (2, 3):
        A, t = rng.normal(size=(dim, 2)), rng.normal(size=dim)
        palm = TEMPLATE_RIGHT[:, :2] @ A.T + t  # wrist, index, middle, ring, pinky MCPs
        for tmpl in (palm, (TEMPLATE_RIGHT[:, :2] * [1, -1]) @ A.T + t):  # either hand
            out = palm_landmarks(tmpl[[0, 4, 1]])  # (wrist, pinky, index) as Pose gives them
            np.testing.assert_allclose(out[PALM], tmpl, atol=1e-12)
            assert np.isnan(np.delete(out, PALM, axis=0)).all()
    assert set(PALM_DERIVED) < set(PALM)


def test_sides_swap_only_in_a_mirrored_image():
    assert pose_side("right", False) == "right" and pose_side("left", False) == "left"
    assert pose_side("right", True) == "left" and pose_side("left", True) == "right"


def test_hand_is_seen_only_when_wrist_index_and_pinky_are_visible():
    body = Body(np.zeros((33, 2)), np.zeros((33, 3)), np.ones(33))
    assert hand_seen(body, "right", 0.5)
    for i in HAND_POINTS["right"]:
        vis = np.ones(33)
        vis[i] = 0.4
        assert not hand_seen(Body(body.px, body.world, vis), "right", 0.5)
        assert hand_seen(Body(body.px, body.world, vis), "left", 0.5)


@pytest.mark.parametrize("seed", range(5))
def test_body_depth_is_exact_for_a_body_of_the_given_shoulder_width(seed):
    rng = np.random.default_rng(seed)
    world = _body(rng)
    size = rng.uniform(0.8, 1.2)  # this person against MediaPipe's generic body
    T = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(1.5, 3.5)])
    xyz = size * world + T
    px = _project(xyz)
    vis = rng.uniform(0.6, 1.0, 33)
    vis[rng.choice(33, 8, replace=False)] = 0.1  # legs out of view: their pixels are wrong
    px[vis < 0.5] += rng.normal(0, 80, (int((vis < 0.5).sum()), 2))
    width = size * float(np.linalg.norm(world[L_SHOULDER] - world[R_SHOULDER]))
    z = body_depths(Body(px, world, vis), K, width, 0.5)
    np.testing.assert_allclose(z, xyz[:, 2], atol=1e-9)
    # a 10 % wider shoulder width puts the whole body 10 % further away
    z_wide = body_depths(Body(px, world, vis), K, 1.1 * width, 0.5)
    assert np.median(z_wide / z) == pytest.approx(1.1, rel=0.02)


def test_observation_of_a_pose_hand_without_depth_is_the_palm_at_the_body_depth():
    rng = np.random.default_rng(7)
    world = _body(rng)
    T = np.array([0.1, 0.0, 2.0])
    xyz = world + T
    px = _project(xyz)
    body = Body(px, world, np.ones(33))
    idx = list(HAND_POINTS["right"])
    hand = RawHand(palm_landmarks(px[idx]), palm_landmarks(world[idx]), 0.9, 0, body)
    width = float(np.linalg.norm(world[L_SHOULDER] - world[R_SHOULDER]))
    cfg = TrackingConfig(model="pose", point="palm", shoulder_width_m=width)
    ob = ObservationBuilder(cfg, KalmanConfig(), point_weights("palm"))
    o = ob.build(0, 0.0, [hand], None, K)
    assert o.detected and o.depth_source == "monocular"
    np.testing.assert_allclose(o.xyz[0], xyz[16], atol=1e-9)  # the right wrist
    np.testing.assert_allclose(o.xyz[PALM], palm_landmarks(xyz[idx])[PALM], atol=1e-3)
    assert np.isnan(np.delete(o.xyz, PALM, axis=0)).all()
    w = point_weights("palm")
    assert np.isfinite(w[PALM] @ o.xyz[PALM]).all()  # the tracked point, as pipeline/track
