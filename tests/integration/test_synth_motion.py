"""`synth --path s | c | line` on a real hand photo: the truth of one demonstration."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.config import SynthConfig
from lfd_daemon.errors import InputError
from lfd_daemon.synth import path as pth


def test_motion_plan_truth_records_the_true_path(shared):
    from lfd_daemon.synth.generate import SynthSpec, plan

    photo = shared / "photos" / "11k_f_palmar_open.jpg"
    syn = plan(SynthSpec(photo, SynthConfig(), 0.085, seed=4, audio=False, path="s"))
    m = syn.truth["motion"]
    assert m["path"] == "s" and m["amplitude_nominal"] == pth.NOMINAL_AMPLITUDE["s"]
    true = np.array(m["true_path_xyz"])
    demo = np.array(m["path_xyz"])
    np.testing.assert_allclose(true[0], m["start_m"], atol=1e-9)
    np.testing.assert_allclose(true[-1], m["goal_m"], atol=1e-9)
    np.testing.assert_allclose(demo[[0, -1]], true[[0, -1]], atol=1e-9)
    assert 0 < np.abs(demo - true).max() < 0.05  # the demonstration is not the true shape
    assert syn.truth["segments"] == [] and syn.truth["keywords"] == []
    assert {e["first_frame"] for e in syn.truth["episodes"]["misregistration"]}
    assert syn.truth["episodes"]["no_hand"] == []
    # the tracked tip follows the curve
    tip = np.array(syn.truth["frames"]["tip_xyz"])
    t = np.array(syn.truth["frames"]["t"])
    c = syn._plan.curve
    np.testing.assert_allclose(tip, pth.position(syn._plan, t), atol=1e-6)  # rounded
    assert c is not None and pytest.approx(m["duration_s"], abs=1e-6) == c.T
    with pytest.raises(InputError, match="--path"):
        plan(SynthSpec(photo, SynthConfig(), 0.085, path="zigzag"))
