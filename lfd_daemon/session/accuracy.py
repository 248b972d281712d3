"""Tracking accuracy against a synthetic recording's ground truth: what a session reports
when its source carries a `truth.json`."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from lfd_daemon.contracts import Accuracy
from lfd_daemon.errors import InputError

log = logging.getLogger(__name__)


def tip_accuracy(t: np.ndarray, pos: np.ndarray, valid: np.ndarray, t_true: np.ndarray,
                 tip_true: np.ndarray, in_view: np.ndarray) -> Accuracy:
    """Median and 95th percentile 3-D tip error (mm) over valid frames with the hand in view
    (None without any), and the valid rate over frames in view. Frames are matched by time."""
    if len(t) != len(t_true) or not np.allclose(t, t_true, atol=1e-3):
        raise ValueError("trajectory and truth frames differ")
    err = np.linalg.norm(pos - tip_true, axis=1) * 1e3
    use = in_view & valid
    if not use.any():
        return Accuracy(None, None, 0.0)
    return Accuracy(float(np.median(err[use])), float(np.percentile(err[use], 95)),
                    float(valid[in_view].mean()) if in_view.any() else 0.0)


def accuracy_against_truth(truth_path: Path | None, trajectory: Path,
                           point: str) -> Accuracy | None:
    """The filtered tip of a written trajectory.csv against the recording's ground truth,
    when it has one (of this point)."""
    if truth_path is None:
        return None
    from lfd_daemon.session.runfiles import read_trajectory
    from lfd_daemon.synth.truth import load_truth

    try:  # the run files are written by now: a bad truth file costs only these figures
        truth = load_truth(truth_path)
        if truth.meta.get("tracked_point", "index_tip") != point:
            log.info("%s holds the truth of another tracked point than %s", truth_path, point)
            return None
        traj = read_trajectory(trajectory)
        return tip_accuracy(traj[:, 0], traj[:, 1:4], traj[:, 7] == 1, truth.t, truth.tip_xyz,
                            truth.hand_visible)
    except (ValueError, InputError) as e:
        log.warning("%s: no accuracy figures (%s)", truth_path, e)
        return None
