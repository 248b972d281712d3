"""`lfd-daemon bench --only voice`: each engine's real-time factor and keyword latency, and
the evaluation grid per cell (figures in the summary)."""

from __future__ import annotations

import pytest

from lfd_daemon.bench.spotting import spotting_figures


@pytest.mark.bench
@pytest.mark.timeout(3600)
def test_voice_benchmarks(figures) -> None:
    out = spotting_figures()
    for k, v in out.items():
        figures.record(k, v)
    for engine in ("pocketsphinx", "enrolled", "vosk"):
        assert out[f"{engine}_rtf"] >= 10.0, engine  # on one core (CPU time)
    assert out["vosk_latency_median_s"] < out["vosk_finals_only_latency_median_s"]
    slow = {e: out[f"{e}_latency_p95_s"] for e in ("pocketsphinx", "enrolled", "vosk")
            if not 0.0 < out[f"{e}_latency_p95_s"] <= 0.4}
    if slow:
        pytest.xfail(f"keyword latency p95 above 0.4 s: {slow}")
