"""The pure pieces of `synth`: depth artefacts, the scene, the renderer, the truth file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth import depth as dm
from lfd_daemon.synth import truth as tr
from lfd_daemon.synth.photo import HandCutout, segment
from lfd_daemon.synth.render import HandPose, dropout_disc, render, similarity, surface_depth
from lfd_daemon.synth.scene import make_scene, scene_depth

K = Intrinsics(306.0, 306.0, 211.5, 119.5, 424, 240)


def test_depth_noise_is_sigma_of_z_and_keeps_holes():
    rng = np.random.default_rng(0)
    for z in (0.5, 1.0, 2.0):
        plane = np.full((200, 200), z, np.float32)
        plane[:10] = 0.0
        noisy = dm.add_noise(plane, rng, 2.5)
        assert (noisy[:10] == 0).all()
        assert np.std(noisy[10:] - z) == pytest.approx(2.5e-3 * z * z, rel=0.03)
    assert dm.sigma_m(np.array(2.0), 1.0) == pytest.approx(0.004)


def test_silhouette_pixels_mix_foreground_and_background():
    rng = np.random.default_rng(1)
    alpha = np.tile(np.linspace(0, 1, 50, dtype=np.float32), (10, 1))
    fg, bg = np.full_like(alpha, 0.6), np.full_like(alpha, 1.5)
    out = dm.composite(bg, fg, alpha, rng, flying_p=1.0)
    edge = (alpha > 0.05) & (alpha < 0.95)
    assert np.all((out[edge] > 0.6) & (out[edge] < 1.5))  # flying pixels: neither surface
    assert np.all(out[alpha >= 0.95] == 0.6) and np.all(out[alpha <= 0.05] == 1.5)


def test_holes_are_sparse_dead_pixels_plus_blobs():
    rng = np.random.default_rng(2)
    none = dm.holes((240, 424), rng, dead_p=0.0, blobs=0.0)
    assert not none.any()
    dead = dm.holes((240, 424), rng, dead_p=0.01, blobs=0.0)
    assert dead.mean() == pytest.approx(0.01, rel=0.15)
    blobs = dm.holes((240, 424), rng, dead_p=0.0, blobs=20.0)
    assert 0.002 < blobs.mean() < 0.1
    d = dm.disc((50, 50), np.array([25.0, 25.0]), 5.0)
    assert d.sum() == pytest.approx(np.pi * 25, rel=0.15) and d[25, 25]


def test_scene_has_the_table_near_and_the_wall_far():
    scene = make_scene(K, np.radians(20.0), near_m=0.9, wall_center_m=1.6)
    z, table = scene_depth(K, scene)
    assert z[-1, int(K.cx)] == pytest.approx(0.9, rel=1e-3)  # bottom row, image centre column
    assert z[int(round(K.cy)), int(K.cx)] == pytest.approx(1.6, rel=0.01)
    assert table[-1].all() and not table[0].any()
    assert np.all(np.isfinite(z)) and z.min() > 0.5


def _cutout() -> HandCutout:
    """A flat synthetic 'hand': an upright rounded bar, tip at the top, 21 landmarks on it."""
    h, w = 160, 60
    yy, xx = np.mgrid[0:h, 0:w]
    alpha = (((xx - 30) / 22.0) ** 2 + ((yy - 85) / 75.0) ** 2 <= 1).astype(np.float32)
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[...] = (200, 150, 120)
    lms = np.column_stack([np.full(21, 30.0), np.linspace(150.0, 14.0, 21)])
    lms[7] = [30.0, 26.0]  # DIP below the TIP (landmark 8)
    lms[8] = [30.0, 12.0]
    lms[9] = [30.0, 90.0]  # wrist (0) at 150 → middle MCP at 90: 60 px
    return HandCutout("bar", rgb, alpha, lms, True, "test")


def test_similarity_puts_the_tip_on_its_projection_at_the_right_size():
    cut = _cutout()
    tip = np.array([0.05, -0.02, 0.7])
    M = similarity(cut, K, tip, 0.3, hand_size_m=0.085)
    px = cut.landmarks_px @ M[:, :2].T + M[:, 2]
    want = [K.fx * tip[0] / tip[2] + K.cx, K.fy * tip[1] / tip[2] + K.cy]
    assert np.allclose(px[8], want)
    assert np.linalg.norm(px[9] - px[0]) == pytest.approx(K.fx * 0.085 / 0.7)
    pose = HandPose(tip, 0.3, (0.2, -0.1))
    assert surface_depth(px[8], K, pose, px) == pytest.approx(0.7)


def test_render_draws_the_hand_and_each_artefact():
    cut = _cutout()
    bg_rgb = np.full((K.height, K.width, 3), 90, np.uint8)
    bg_depth = np.full((K.height, K.width), 1.5, np.float32)
    tip = np.array([0.0, -0.05, 0.6])
    pose = HandPose(tip, 0.0, (0.0, 0.0))

    def draw(seed: int = 0, **kw):
        return render(cut, K, bg_rgb, bg_depth, pose, np.random.default_rng(seed),
                      hand_size_m=0.085, noise_mm=2.5, **kw)

    plain = draw()
    centre, radius = dropout_disc(plain.landmarks_px)
    u, v = np.rint(centre).astype(int)
    assert abs(plain.depth_m[v, u] - 0.6) < 0.01  # the fingertip's depth is there
    assert np.allclose(plain.landmarks_m[8], tip, atol=1e-9)
    hand = np.abs(plain.rgb.astype(int) - 90).max(axis=2) > 30
    assert hand[v, u] and hand.sum() > 1000

    gone = draw(tip_dropout=True).depth_m
    assert (gone[v - 2:v + 3, u - 2:u + 3] == 0).all()
    assert np.abs(gone[v + 40, u] - 0.6) < 0.02, "the rest of the hand keeps its depth"

    nohand = draw(visible=False)
    assert not (np.abs(nohand.rgb.astype(int) - 90).max(axis=2) > 30).any()
    assert not (np.abs(nohand.depth_m - 0.6) < 0.1).any()

    shifted = draw(depth_offset_px=(25.0, 0.0)).depth_m
    near = (shifted > 0) & (shifted < 1.0)
    assert np.nonzero(near)[1].mean() == pytest.approx(np.nonzero(hand)[1].mean() + 25, abs=2)


def test_plain_background_cut_out_and_busy_background_refused():
    img = np.full((300, 200, 3), 250, np.uint8)
    img[60:280, 70:130] = (190, 140, 120)  # skin on white
    lms = np.column_stack([np.full(21, 100.0), np.linspace(270.0, 70.0, 21)])
    mask = segment(img, lms)
    assert mask[150, 100] == 1 and mask[10, 10] == 0
    assert mask.sum() == pytest.approx(220 * 60, rel=0.1)
    busy = np.random.default_rng(3).integers(0, 255, (300, 200, 3)).astype(np.uint8)
    with pytest.raises(InputError, match="not plain"):
        segment(busy, lms)


def test_truth_file_round_trips(tmp_path):
    n = 4
    t = np.arange(n) / 15.0
    px = np.random.default_rng(4).uniform(0, 200, (n, 21, 2))
    xyz = np.random.default_rng(5).uniform(0.1, 0.9, (n, 21, 3))
    visible = np.array([True, True, False, True])
    d = {"format": tr.FORMAT, "version": tr.VERSION, "seed": 3, "photo": {"file": "p.jpg"},
         "hand_size_m": 0.085, "fps": 15.0, "depth_noise_mm": 2.5, "audio_offset_s": -0.1,
         "intrinsics": {"fx": 300.0, "fy": 300.0, "cx": 211.5, "cy": 119.5, "width": 424,
                        "height": 240, "dist": [0.0] * 5},
         "keywords": [{"word": "grasp", "t_start": 0.1, "t_end": 0.4, "voice": "en-us"}],
         "segments": [], "phases": [], "scene": {"pitch_deg": 20.0},
         "episodes": {"dropout": [{"first_frame": 1, "last_frame": 2, "t_start": 0.0667,
                                   "t_end": 0.1333}],
                      "misregistration": [], "no_hand": [{"first_frame": 2, "last_frame": 2,
                                                          "t_start": 0.1333, "t_end": 0.1333}]},
         "frames": tr.frames_json(t, px, xyz, visible)}
    tr.dump(d, tmp_path / "truth.json")
    got = tr.load_truth(tmp_path)
    assert got.tip_xyz == pytest.approx(xyz[:, 8], abs=1e-6)
    assert got.landmarks_px == pytest.approx(px, abs=1e-3)
    assert got.dropout.tolist() == [False, True, True, False]
    assert got.no_hand.tolist() == [False, False, True, False]
    assert got.hand_visible.tolist() == visible.tolist()
    assert got.keywords[0].word == "grasp" and got.meta["scene"] == {"pitch_deg": 20.0}
    assert tr.truth_path(tmp_path / "rec.db3") == tmp_path / "rec.truth.json"
    (tmp_path / "bad.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="not a synthetic truth"):
        tr.load_truth(tmp_path / "bad.json")
    with pytest.raises(InputError, match="no truth file"):
        tr.load_truth(tmp_path / "missing.db3")


def test_turned_plane_is_a_rigid_hand_in_perspective():
    """The homography and the plane depth put the cut-out's points where the turned plane
    really is: deprojected and turned back, they are the flat photo, scaled, about the tip."""
    from lfd_daemon import quaternion as qt
    from lfd_daemon.synth.render import apply_map, homography, plane_depth

    cut = _cutout()
    tip = np.array([0.04, -0.03, 0.65])
    q = qt.exp(np.array([np.radians(20.0), np.radians(-25.0), np.radians(55.0)]))
    H = homography(cut, K, tip, q, hand_size_m=0.085)
    px = apply_map(H, cut.landmarks_px)
    z = plane_depth(px, K, tip, q)
    xyz = np.column_stack([(px - (K.cx, K.cy)) / (K.fx, K.fy) * z[:, None], z])
    assert np.allclose(xyz[8], tip, atol=1e-12)
    local = (xyz - tip) @ qt.to_matrix(q)  # back into the photo plane's axes
    flat = (cut.landmarks_px - cut.landmarks_px[8]) * 0.085 / cut.hand_px
    assert np.allclose(local[:, :2], flat, atol=1e-12) and np.allclose(local[:, 2], 0, atol=1e-12)
    pose = HandPose(tip, 0.0, (0.0, 0.0), q)
    assert surface_depth(px[8], K, pose, px) == pytest.approx(0.65)
    # the identity turn is the upright similarity
    M = similarity(cut, K, tip, 0.0, hand_size_m=0.085)
    assert np.allclose(apply_map(homography(cut, K, tip, np.array([1.0, 0, 0, 0]), 0.085),
                                 cut.landmarks_px), apply_map(M, cut.landmarks_px))


def test_turned_render_draws_the_hand_where_its_landmarks_are():
    from lfd_daemon import quaternion as qt

    cut = _cutout()
    bg_rgb = np.full((K.height, K.width, 3), 90, np.uint8)
    bg_depth = np.full((K.height, K.width), 1.5, np.float32)
    q = qt.exp(np.array([0.3, -0.4, 0.9]))
    pose = HandPose(np.array([0.0, -0.02, 0.6]), 0.0, (0.0, 0.0), q)
    r = render(cut, K, bg_rgb, bg_depth, pose, np.random.default_rng(0), hand_size_m=0.085,
               noise_mm=0.0)
    for i in (0, 9, 4):  # on the bar, away from its rounded ends
        u, v = np.rint(r.landmarks_px[i]).astype(int)
        assert abs(int(r.rgb[v, u, 0]) - 200) < 15
        assert r.depth_m[v, u] == 0 or abs(r.depth_m[v, u] - r.landmarks_m[i, 2]) < 0.01
