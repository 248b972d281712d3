"""The pinch's aperture as MediaPipe and the depth see it, against synthetic truth (issue 15,
the pinch; slow: four recordings through `process`, about a minute each on a loaded machine).

Every open-hand photo warped to pinch (`synth --pinch`: closed at each grasp, half-closed
while reaching, open after the release), with seeds and distances the warp was not shaped on
(it was shaped on 11k_m_dorsal seed 31 and 11k_f_palmar seed 7), run through `process` (no
frame dropped). The aperture is |xyz[4] - xyz[8]| of the landmarks it wrote (MediaPipe's
pixels at their depth, perception/depth.py, before the filter); the truth's is that of the
warped landmarks on the rendered surface. Errors are reported by openness too: the closed
hand is where the warp is least like a real pinch.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.synth.truth import load_truth

CASES = (  # (photo, seed, distance m)
    ("11k_f_dorsal_open.jpg", 51, 0.6),
    ("11k_f_palmar_open.jpg", 52, 0.65),
    ("11k_m_dorsal_open.jpg", 53, 0.7),
    ("11k_m_palmar_open.jpg", 54, 0.6),
)


@pytest.mark.slow
def test_pinch_aperture_against_truth(shared, tmp_path, figures):
    every = []
    for photo, seed, dist in CASES:
        d = tmp_path / str(seed)
        assert main(["synth", "--photo", str(shared / "photos" / photo), "--out", str(d / "rec"),
                     "--seed", str(seed), "--distance", str(dist), "--fps", "15",
                     "--no-audio", "--pinch"]) == 0
        assert main(["process", "--source", str(d / "rec"), "--out", str(d / "run")]) == 0
        truth = load_truth(d / "rec")
        lm = np.load(d / "run" / "landmarks.npz")
        assert truth.aperture_m is not None and truth.openness is not None
        assert len(lm["t"]) == len(truth.t)
        raw = np.linalg.norm(lm["xyz"][:, 4] - lm["xyz"][:, 8], axis=1)
        seen = np.isfinite(raw)
        err = (raw - truth.aperture_m) * 1000.0
        closed = seen & (truth.openness < 0.05)
        name = photo.removesuffix("_open.jpg")
        figures.record(f"pinch {name}: aperture span", float(np.ptp(truth.aperture_m)) * 1000,
                       "mm")
        figures.record(f"pinch {name}: aperture error median |e|",
                       float(np.median(np.abs(err[seen]))), "mm")
        figures.record(f"pinch {name}: aperture error p95 |e|",
                       float(np.percentile(np.abs(err[seen]), 95)), "mm")
        figures.record(f"pinch {name}: closed-hand truth aperture median",
                       float(np.median(truth.aperture_m[closed])) * 1000, "mm")
        figures.record(f"pinch {name}: closed-hand error median (signed)",
                       float(np.median(err[closed])), "mm")
        assert seen.mean() >= 0.9
        every.append(err[seen])
    e = np.abs(np.concatenate(every))
    figures.record("pinch all: aperture error median |e|", float(np.median(e)), "mm", "<= 10")
    figures.record("pinch all: aperture error p95 |e|", float(np.percentile(e, 95)), "mm")
    assert np.median(e) <= 10.0
