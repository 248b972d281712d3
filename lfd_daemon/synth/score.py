"""Tracking accuracy against a synthetic recording's truth (pure): the issue-3 figures.

The error of a frame is ‖filtered tracked point − truth tip‖ (camera frame C); frames are
matched by index (one trajectory row per colour frame), so the clocks must agree too.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.synth.truth import Truth

LIMITS_MM = {"median_mm": 10.0, "p95_mm": 25.0, "dropout_max_mm": 20.0,
             "no_hand_max_mm": 40.0, "misregistered_max_mm": 25.0}
MIN_VALID_IN_VIEW = 0.97


def errors_m(truth: Truth, t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """(N,) tip error per frame in metres, NaN where the track had no position."""
    if len(t) != len(truth.t):
        raise InputError(f"{len(t)} trajectory rows for {len(truth.t)} frames of truth")
    if not np.allclose(t, truth.t, atol=1e-3):
        raise InputError("trajectory and truth times differ: not the same recording")
    return np.linalg.norm(np.asarray(xyz, float) - truth.tip_xyz, axis=1)


def score(truth: Truth, t: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """The figures: median, p95 and valid share over frames with the hand in view, and the
    largest error in each kind of artefact episode (inf if the track was lost there)."""
    err = errors_m(truth, t, xyz) * 1e3
    valid = np.asarray(valid, bool) & np.isfinite(err)
    view = truth.hand_visible
    e = err[view & valid]

    def worst(mask: np.ndarray) -> float:
        if not mask.any():
            return float("nan")
        return float(err[mask].max()) if valid[mask].all() else float("inf")

    return {
        "frames": float(len(err)),
        "valid_in_view": float(valid[view].mean()) if view.any() else float("nan"),
        "median_mm": float(np.median(e)) if e.size else float("nan"),
        "p95_mm": float(np.percentile(e, 95)) if e.size else float("nan"),
        "dropout_max_mm": worst(truth.dropout),
        "no_hand_max_mm": worst(truth.no_hand),
        "misregistered_max_mm": worst(truth.misregistered),
    }


def passes(s: dict[str, float]) -> bool:
    """Every figure within the issue's limit (an episode kind that did not occur passes)."""
    ok = s["valid_in_view"] >= MIN_VALID_IN_VIEW
    return ok and all(not s[k] > lim for k, lim in LIMITS_MM.items())  # NaN: not there


def describe(s: dict[str, float]) -> str:
    """One line for the terminal."""
    def mm(k: str) -> str:
        return f"{s[k]:.1f}" if np.isfinite(s[k]) else ("lost" if s[k] > 0 else "-")

    return (f"tip error vs truth: median {mm('median_mm')} mm, p95 {mm('p95_mm')} mm, valid "
            f"{s['valid_in_view']:.1%} in view; worst in dropout {mm('dropout_max_mm')} mm, "
            f"no hand {mm('no_hand_max_mm')} mm, misregistered "
            f"{mm('misregistered_max_mm')} mm")
