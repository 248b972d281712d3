"""`synth --path s | c | line`: one free-form demonstration, its variations and its truth."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth import path as pth

K = Intrinsics(306.0, 306.0, 211.5, 119.5, 424, 240)
UP = np.array([0.0, -np.cos(0.35), np.sin(0.35)])  # world up in C, a camera pitched down


def test_shapes():
    u = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(pth.shape("s", u), [0, 1, 0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(pth.shape("c", u), np.sin(np.pi * u), atol=1e-12)
    assert not pth.shape("line", u).any()


@pytest.mark.parametrize("path", ["s", "c", "line"])
def test_demonstrations_vary_within_their_spreads_and_keep_start_and_goal(path):
    amps, durs = [], []
    for seed in range(40):
        plan = pth.sample_motion(K, path, 0.65, UP, np.random.default_rng(seed))
        c = plan.curve
        assert c is not None and not plan.moves and not plan.grasp_t
        assert [p.label for p in plan.phases] == ["rest", "motion", "rest"]
        length = np.linalg.norm(c.chord_m)
        assert pth.CHORD_M[0] <= length <= pth.CHORD_M[1]
        assert abs(c.across @ c.chord_m) < 1e-12 and c.across @ UP > 0.9
        ends = pth.position(plan, np.array([0.0, c.t0, c.t0 + c.T, plan.duration_s]))
        np.testing.assert_allclose(ends[:2], [c.start_m] * 2, atol=1e-12)
        np.testing.assert_allclose(ends[2:], [c.start_m + c.chord_m] * 2, atol=1e-12)
        u = np.linspace(0, 1, 401)
        pts = c.at_progress(u, noise=False)
        across = (pts - c.start_m) @ c.across / length
        np.testing.assert_allclose(across, c.amplitude * pth.shape(path, u), atol=1e-12)
        dev = c.at_progress(u) - pts  # the demonstration's own smooth deviation
        assert np.abs(dev).max() < 6 * pth.NOISE_M * 3
        amps.append(c.amplitude / pth.NOMINAL_AMPLITUDE[path] if path != "line" else 1.0)
        durs.append(c.T / pth.MOTION_S)
    assert min(amps) >= 0.85 and max(amps) <= 1.15
    assert 0.8 <= min(durs) < 0.9 and 1.1 < max(durs) <= 1.2  # the spread is used
    if path != "line":
        assert min(amps) < 0.92 and max(amps) > 1.08
