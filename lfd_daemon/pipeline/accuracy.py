"""Tracking accuracy against a synthetic recording's ground truth (pure): what `process`
reports when the source carries a `truth.json`."""

from __future__ import annotations

import numpy as np


def tip_accuracy(t: np.ndarray, pos: np.ndarray, valid: np.ndarray, t_true: np.ndarray,
                 tip_true: np.ndarray, in_view: np.ndarray) -> dict[str, float | None]:
    """Median and 95th percentile 3-D tip error (mm) over valid frames with the hand in view
    (None without any), and the valid rate over frames in view. Frames are matched by time."""
    if len(t) != len(t_true) or not np.allclose(t, t_true, atol=1e-3):
        raise ValueError("trajectory and truth frames differ")
    err = np.linalg.norm(pos - tip_true, axis=1) * 1e3
    use = in_view & valid
    if not use.any():
        return {"median_mm": None, "p95_mm": None, "valid_in_view": 0.0}
    return {"median_mm": float(np.median(err[use])),
            "p95_mm": float(np.percentile(err[use], 95)),
            "valid_in_view": float(valid[in_view].mean()) if in_view.any() else 0.0}
