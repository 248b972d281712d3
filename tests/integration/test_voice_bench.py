"""`lfd-daemon bench --only voice`: each engine's real-time factor and keyword latency."""

from __future__ import annotations

import pytest

from lfd_daemon.voice.bench import run_benchmarks


@pytest.mark.bench
def test_voice_benchmarks(figures) -> None:
    out = run_benchmarks()
    for k, v in out.items():
        figures.record(k, v)
    assert out["pocketsphinx_rtf"] > 5.0  # about 40x real time on 2 idle cores
    assert 0.0 < out["pocketsphinx_latency_median_s"] < 0.5
    assert out["pocketsphinx_found_frac"] >= 0.9
    assert out["vosk_rtf"] > 5.0
    assert out["vosk_latency_median_s"] < out["vosk_finals_only_latency_median_s"]
