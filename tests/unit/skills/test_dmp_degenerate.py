"""Degenerate input: too few samples, start equal to goal, NaN samples, bad rollout requests.
Each gives a clear error or the documented fallback, never NaN weights."""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import rest_to_rest, rms

from lfd_daemon.errors import InputError
from lfd_daemon.messages import Segment
from lfd_daemon.skills import DmpParams, SegmentRejected, Skill, TaskModel, demo_from_segment

PARAMS = DmpParams()
START = np.array([0.4, -0.1, 0.2])
GOAL = np.array([0.6, 0.1, 0.25])


def _segment(t, pos, vel, label="reach") -> Segment:
    return Segment(label, float(t[0]), float(t[-1]), 0, t, pos, vel)


def _learn(seg: Segment, variant: str = "goal") -> Skill:
    skill = Skill(seg.label, variant, PARAMS)
    skill.absorb(demo_from_segment(seg, np.eye(4), PARAMS.n_samples), 0)
    return skill


@pytest.mark.parametrize("n", [1, 2])
def test_one_or_two_samples_are_rejected_with_a_reason(n):
    t, pos, vel = rest_to_rest(START, GOAL, 1.0, n)  # spans the whole second
    seg = _segment(t, pos, vel)
    with pytest.raises(SegmentRejected, match=rf"{n} samples, need at least 8"):
        demo_from_segment(seg, np.eye(4), PARAMS.n_samples)
    task = TaskModel()
    notices = task.absorb([seg], np.eye(4))
    assert [x.kind for x in notices] == ["skill_rejected"]
    assert "need at least 8" in notices[0].message
    assert task.skills["reach"].count == 0
    assert np.all(task.skills["reach"].weights == 0.0)  # nothing learned, and not NaN
    with pytest.raises(InputError, match="has not absorbed"):
        task.skills["reach"].rollout(START, GOAL)


def test_too_short_and_non_increasing_time_are_rejected():
    t, pos, vel = rest_to_rest(START, GOAL, 0.2, 21)  # 21 samples but 0.2 s
    with pytest.raises(SegmentRejected, match=r"0\.200s long, need at least 0\.25s"):
        demo_from_segment(_segment(t, pos, vel), np.eye(4), PARAMS.n_samples)
    t, pos, vel = rest_to_rest(START, GOAL, 1.0, 101)
    t = t.copy()
    t[50] = t[49]
    with pytest.raises(SegmentRejected, match="not strictly increasing"):
        demo_from_segment(_segment(t, pos, vel), np.eye(4), PARAMS.n_samples)
    with pytest.raises(SegmentRejected, match="shapes"):
        demo_from_segment(_segment(t, pos[:, :2], vel), np.eye(4), PARAMS.n_samples)
    with pytest.raises(SegmentRejected, match="no samples"):
        demo_from_segment(Segment("grasp", 1.0, 1.0), np.eye(4), PARAMS.n_samples)


def test_nan_samples_are_dropped_as_documented():
    """Fallback: rows with any non-finite value are dropped before the length rules, so the
    skill equals one learned from the clean rows alone."""
    t, pos, vel = rest_to_rest(START, GOAL, 1.0, 101)
    bad = np.array([0, 17, 18, 19, 60, 100])
    pos_nan, vel_nan, t_nan = pos.copy(), vel.copy(), t.copy()
    pos_nan[[0, 17, 60], [0, 1, 2]] = np.nan
    vel_nan[18, 0] = np.inf
    t_nan[19] = np.nan
    pos_nan[100] = np.nan
    keep = np.setdiff1d(np.arange(101), bad)
    noisy = _learn(_segment(t_nan, pos_nan, vel_nan))
    clean = _learn(_segment(t[keep], pos[keep], vel[keep]))
    assert np.all(np.isfinite(noisy.weights))
    assert np.array_equal(noisy.weights, clean.weights)
    ro = noisy.rollout(START, GOAL, 1.0, np.zeros(3))
    assert np.all(np.isfinite(ro.pos)) and np.linalg.norm(ro.pos[-1] - GOAL) < 1e-3

    all_nan = _segment(t, np.full_like(pos, np.nan), vel)
    with pytest.raises(SegmentRejected, match="0 samples after dropping 101 non-finite"):
        demo_from_segment(all_nan, np.eye(4), PARAMS.n_samples)
    mostly = pos.copy()
    mostly[5:] = np.nan
    with pytest.raises(SegmentRejected, match="5 samples after dropping 96"):
        demo_from_segment(_segment(t, mostly, vel), np.eye(4), PARAMS.n_samples)


@pytest.mark.parametrize("variant", ["goal", "goal_velocity"])
def test_start_equal_to_goal_translates_the_shape(variant, figures):
    """A loop that comes back to where it started: canonical fallback (no rotation, 2 cm
    scale); the rollout from elsewhere is the same loop, translated."""
    t = np.linspace(0.0, 1.2, 121)
    s = t / 1.2
    bump = 64 * s**3 * (1 - s) ** 3
    bump_d = 64 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2) / 1.2
    loop = np.array([0.1, 0.05, 0.08])
    pos = START + np.outer(bump, loop)
    vel = np.outer(bump_d, loop)
    skill = _learn(_segment(t, pos, vel, "position"), variant)
    assert np.all(np.isfinite(skill.weights))
    gv = np.zeros(3) if variant == "goal_velocity" else None
    here = skill.rollout(START, START, 1.2, np.zeros(3), gv)
    other = np.array([0.2, 0.3, 0.1])
    there = skill.rollout(other, other, 1.2, np.zeros(3), gv)
    at = np.column_stack([np.interp(t, here.t_s, here.pos[:, d]) for d in range(3)])
    err_here = rms(at, pos)
    err_shift = float(np.max(np.abs(there.pos - other - (here.pos - START))))
    figures.record(f"loop_repro_{variant}_mm", err_here * 1e3, "mm", "< 2")
    figures.record(f"loop_translation_{variant}_mm", err_shift * 1e3, "mm", "< 1e-6")
    assert err_here < 2e-3
    assert err_shift < 1e-9
    assert np.linalg.norm(there.pos[-1] - other) < 1e-3


def test_a_hand_at_rest_learns_zero_motion():
    t = np.linspace(0.0, 1.0, 31)
    seg = _segment(t, np.tile(START, (31, 1)), np.zeros((31, 3)))
    skill = _learn(seg)
    assert np.all(np.isfinite(skill.weights))
    assert np.max(np.abs(skill.weights)) < 1e-9
    ro = skill.rollout(START, START)
    assert np.max(np.abs(ro.pos - START)) < 1e-12


def test_bad_rollout_requests_and_frames_are_clear_errors():
    t, pos, vel = rest_to_rest(START, GOAL, 1.0, 101)
    skill = _learn(_segment(t, pos, vel))
    with pytest.raises(InputError, match="finite"):
        skill.rollout(START, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(InputError, match="finite"):
        skill.rollout(np.array([np.inf, 0.0, 0.0]), GOAL)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="duration"):
            skill.rollout(START, GOAL, bad)
    with pytest.raises(InputError, match="no goal velocity"):
        skill.rollout(START, GOAL, 1.0, None, np.ones(3))
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InputError, match="T_base_camera"):
        demo_from_segment(_segment(t, pos, vel), T, PARAMS.n_samples)
