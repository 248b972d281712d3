"""The designed pick-and-place path, its timeline and the artefact episodes (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth import path as pth

K = Intrinsics(306.0, 306.0, 211.5, 119.5, 424, 240)
UP = np.array([0.0, -np.cos(0.35), -np.sin(0.35)])
# A hand 17 cm from wrist to tip, fingers up in the image, as offsets from the tip (m).
OFFSETS = np.column_stack([np.linspace(-0.03, 0.0, 21), np.linspace(0.17, 0.0, 21)])


def _plan(seed: int, distance: float = 0.65, cycles: int = 1) -> pth.Plan:
    """As `synth` does: draw again until the hand fits the view."""
    rng = np.random.default_rng(seed)
    for _ in range(60):
        try:
            kp = pth.sample_keypoints(K, OFFSETS, distance, cycles, UP, rng)
        except ValueError:
            continue
        return pth.build_plan(kp, UP, rng)
    raise AssertionError("no plan fits")


def test_min_jerk_is_smooth_at_both_ends():
    s = np.linspace(0, 1, 1001)
    y = pth.min_jerk(s)
    assert y[0] == 0 and y[-1] == pytest.approx(1.0)
    v = np.gradient(y, s)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    assert pth.min_jerk(np.array([-1.0, 2.0])).tolist() == [0.0, 1.0]


@pytest.mark.parametrize("seed", range(5))
def test_phases_tile_the_cycle_in_order_and_the_tip_rests_at_grasp_and_release(seed):
    plan = _plan(seed, cycles=2)
    labels = [p.label for p in plan.phases]
    cycle = ["rest", "reach", "grasp", "move", "position", "release", "retreat"]
    assert labels == cycle * 2 + ["rest"]
    starts = np.array([p.t_start for p in plan.phases])
    assert np.all(np.diff(starts) > 0)
    for g, r in zip(plan.grasp_t, plan.release_t, strict=True):
        t = np.array([g - 0.02, g, g + 0.02, r - 0.02, r, r + 0.02])
        v = np.linalg.norm(np.gradient(pth.position(plan, t), t, axis=0), axis=1)
        assert v.max() < 0.02, "the hand pauses at the grasp and before the release"


@pytest.mark.parametrize("seed", range(5))
def test_the_final_approach_is_its_own_prominent_speed_peak(seed):
    """The segmenter splits move/position at the last peak of ≥ 30 % prominence."""
    plan = _plan(seed)
    by = {p.label: p for p in plan.phases}
    t = np.arange(0, plan.duration_s, 0.002)
    v = np.linalg.norm(np.gradient(pth.position(plan, t), t, axis=0), axis=1)
    mv, ps = by["move"], by["position"]
    v_move = v[(t >= mv.t_start) & (t < mv.t_end)].max()
    v_app = v[(t >= ps.t_start) & (t < ps.t_end)].max()
    v_min = v[(t >= mv.t_end - 0.05) & (t <= ps.t_start + 0.05)].min()
    assert v_app - v_min >= 0.3 * v_move
    assert 0.2 < v_move < 1.0, "a human pick-and-place speed"


@pytest.mark.parametrize("distance", [0.45, 0.65, 0.85])
def test_the_hand_stays_in_the_image(distance):
    for seed in range(3):
        plan = _plan(seed, distance)
        t = pth.frame_times(plan, 15.0)
        tips = pth.position(plan, t)
        assert pth.fits(K, tips, pth.roll_rad(plan, t), OFFSETS)
        assert np.all(np.abs(tips[:, 2] - distance) <= pth.DEPTH_SPREAD * distance + 0.08)


@pytest.mark.parametrize("fps", [15.0, 30.0])
def test_episodes_last_at_least_their_stated_time_inside_their_phases(fps):
    plan = _plan(3, cycles=2)
    t = pth.frame_times(plan, fps)
    vel = np.gradient(pth.project(K, pth.position(plan, t)), t, axis=0)
    eps = pth.place_episodes(plan, fps, np.random.default_rng(0), dropout_s=0.3, misreg_s=0.4,
                             no_hand_s=0.15, misreg_px=(20.0, 30.0), image_vel=vel)
    want = {"dropout": 0.3, "misregistration": 0.4, "no_hand": 0.15}
    assert sorted(e.kind for e in eps) == sorted(list(want) * 2)
    phases = {p.label: [q for q in plan.phases if q.label == p.label] for p in plan.phases}
    home = {"misregistration": ["move"], "dropout": ["reach", "position"], "no_hand": ["retreat"]}
    for e in eps:
        n = e.last - e.first + 1
        assert want[e.kind] <= n / fps < want[e.kind] + 1 / fps
        assert e.t_start == pytest.approx(e.first / fps)
        starts_in = [p for lab in home[e.kind] for p in phases[lab]
                     if p.t_start - 1 / fps <= e.t_start <= p.t_end]
        assert starts_in, f"{e.kind} at {e.t_start:.2f} s starts outside its phase"
        if e.kind != "dropout":  # the dropout may run on into the pause at the pick
            assert e.t_end <= starts_in[0].t_end
        if e.kind == "misregistration":
            assert 20.0 <= np.hypot(*e.offset_px) <= 30.0
    masks = pth.episode_masks(eps, len(t))
    assert sum(m.sum() for m in masks.values()) == sum(e.last - e.first + 1 for e in eps)


def test_same_seed_same_plan_and_other_seed_other_plan():
    a, b, c = _plan(7), _plan(7), _plan(8)
    t = np.linspace(0, 5, 50)
    assert np.array_equal(pth.position(a, t), pth.position(b, t))
    assert not np.allclose(pth.position(a, t), pth.position(c, t))


def test_hand_pixels_scale_with_inverse_depth():
    tip = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    px = pth.hand_pixels(K, tip, np.zeros(2), OFFSETS)
    span = np.linalg.norm(px[:, 0] - px[:, -1], axis=1)
    assert span[0] == pytest.approx(2 * span[1])
    assert np.allclose(px[:, -1], [K.cx, K.cy])  # the last offset is the tip itself
