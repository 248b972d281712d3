"""Cost of online segmentation: per hand state, and at release (smoothing + split)."""

from __future__ import annotations

import time

import numpy as np

from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import SegmentationConfig
from lfd_daemon.messages import HandState, VoiceEvent
from lfd_daemon.segmentation.online import OnlineSegmenter


def _states(duration_s: float, fps: float = 30.0) -> list[HandState]:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, duration_s, 1.0 / fps)
    u = np.clip(t / duration_s, 0.0, 1.0)[:, None]
    pos = np.array([0.0, 0.1, 0.8]) + (10 * u**3 - 15 * u**4 + 6 * u**5) * [0.3, -0.1, 0.0]
    pos += 0.003 * rng.standard_normal(pos.shape)
    return [HandState(i, ti, True, p, np.zeros(3), np.tile(p, (21, 1)), False)
            for i, (ti, p) in enumerate(zip(t, pos, strict=True))]


def run_benchmarks(window_s: float = 4.0) -> list[Figure]:
    """Median per-state cost (µs) and the cost of the release that cuts a `window_s` window."""
    states = _states(window_s + 1.0)
    seg = OnlineSegmenter(SegmentationConfig())
    seg.on_voice(VoiceEvent("grasp", 0.5, 0.8, 0.5, 1.0, "bench"))
    per_state = []
    for s in states:
        t0 = time.perf_counter()
        seg.on_state(s)
        per_state.append(1e6 * (time.perf_counter() - t0))
    t0 = time.perf_counter()
    out = seg.on_voice(VoiceEvent("release", 0.5 + window_s, 0.8 + window_s, 0.5 + window_s,
                                  1.0, "bench"))
    release_ms = 1e3 * (time.perf_counter() - t0)
    if [getattr(o, "label", o) for o in out] != ["move", "position", "release"]:
        raise RuntimeError(f"segmentation benchmark cut {out}")
    return [Figure.of("segment_state_us", "µs", per_state),
            Figure.of(f"segment_release_{window_s:g}s_ms", "ms", [release_ms])]
