"""Scoring a trajectory against synthetic truth: the issue-3 figures, computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth.score import describe, passes, score
from lfd_daemon.synth.truth import Truth

N = 20


def _truth() -> Truth:
    t = np.arange(N) / 10.0
    tip = np.column_stack([np.linspace(0, 0.2, N), np.zeros(N), np.full(N, 0.6)])
    flags = {k: np.zeros(N, bool) for k in ("dropout", "misregistered", "no_hand")}
    flags["dropout"][3:6] = True
    flags["misregistered"][8:10] = True
    flags["no_hand"][14:16] = True
    return Truth(t=t, tip_xyz=tip, tip_px=np.zeros((N, 2)), landmarks_px=np.zeros((N, 21, 2)),
                 landmarks_xyz=np.zeros((N, 21, 3)), hand_visible=~flags["no_hand"],
                 episodes=(), keywords=(), segments=(), phases=(),
                 intrinsics=Intrinsics(300.0, 300.0, 200.0, 120.0, 400, 240), fps=10.0,
                 hand_size_m=0.085, depth_noise_mm=2.5, audio_offset_s=None, photo="p",
                 seed=0, meta={}, **flags)


def test_figures_match_a_hand_computation():
    truth = _truth()
    xyz = truth.tip_xyz.copy()
    off = np.zeros(N)
    off[:] = 0.002
    off[4] = 0.015  # worst in the dropout
    off[9] = 0.020  # worst misregistered
    off[15] = 0.035  # worst without a hand
    xyz[:, 0] += off
    s = score(truth, truth.t, xyz, np.ones(N, bool))
    view = ~truth.no_hand
    assert s["median_mm"] == pytest.approx(2.0)
    assert s["p95_mm"] == pytest.approx(np.percentile(off[view] * 1e3, 95))
    assert s["dropout_max_mm"] == pytest.approx(15.0)
    assert s["misregistered_max_mm"] == pytest.approx(20.0)
    assert s["no_hand_max_mm"] == pytest.approx(35.0)
    assert s["valid_in_view"] == 1.0 and passes(s)
    assert "median 2.0 mm" in describe(s)


def test_a_lost_track_in_an_episode_fails_and_mismatched_rows_are_refused():
    truth = _truth()
    xyz = truth.tip_xyz.copy()
    valid = np.ones(N, bool)
    xyz[15] = np.nan
    valid[15] = False
    s = score(truth, truth.t, xyz, valid)
    assert s["no_hand_max_mm"] == float("inf") and not passes(s)
    assert "no hand lost" in describe(s)
    with pytest.raises(InputError, match="rows"):
        score(truth, truth.t[:-1], xyz[:-1], valid[:-1])
    with pytest.raises(InputError, match="times differ"):
        score(truth, truth.t + 0.05, xyz, valid)
