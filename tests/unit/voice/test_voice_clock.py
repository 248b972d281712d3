"""Audio timestamps: stream samples → run clock, and microphone block anchoring."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.voice.clock import MicClock, SampleTimeline


def test_timeline_follows_each_chunks_anchor() -> None:
    tl = SampleTimeline(16000)
    tl.add(1600, 10.0)
    tl.add(1600, 10.1)
    tl.add(1600, 10.25)  # re-anchored: this chunk starts 50 ms later than the count says
    assert tl.time_at(0) == pytest.approx(10.0)
    assert tl.time_at(800) == pytest.approx(10.05)
    assert tl.time_at(1600 + 160) == pytest.approx(10.11)
    assert tl.time_at(3200 + 16) == pytest.approx(10.251)
    assert tl.total == 4800
    with pytest.raises(ValueError):
        SampleTimeline().time_at(0)


def test_mic_clock_ignores_callback_jitter_and_follows_drift() -> None:
    """Blocks captured at t0 + n/fs·(1+drift) arrive late by latency + jitter ≥ 0."""
    fs, block, latency, t0 = 16000, 1600, 0.02, 100.0
    drift = 50e-6  # the sound card runs 50 ppm fast against monotonic()
    rng = np.random.default_rng(0)
    clock = MicClock(fs, reanchor_s=10.0)
    errs = []
    for k in range(3000):  # 300 s
        n_end = (k + 1) * block
        captured_end = t0 + n_end / fs * (1 - drift)
        arrival = captured_end + latency + rng.exponential(0.004)
        t = clock.stamp(block, arrival, latency)
        errs.append(t - (t0 + k * block / fs * (1 - drift)))
    errs = np.abs(errs[100:])  # after the first anchoring
    assert errs.max() < 0.004  # jitter is not followed, 15 ms of total drift is
