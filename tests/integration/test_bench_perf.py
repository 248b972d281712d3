"""The end-to-end performance goals of issue 12, as benchmarks (`pytest -m bench`, out of the
default run): measured on this machine, with whatever else it runs (the load is recorded with
the figures, `os.getloadavg()`: a figure taken under load is contaminated)."""

from __future__ import annotations

import os

import pytest

from lfd_daemon.bench import live_latency, process_overhead, startup


def _by_name(figures_list) -> dict:
    return {f.name: f for f in figures_list}


def _load(figures) -> None:
    figures.record("loadavg_1min", os.getloadavg()[0], "", f"cores {os.cpu_count()}")


@pytest.mark.bench
@pytest.mark.timeout(600)
def test_process_takes_little_more_than_mediapipe_alone(figures) -> None:
    res = _by_name(process_overhead.run_benchmarks())
    _load(figures)
    proc = res["process_s"]
    figures.record("process_s", proc.median, "s")
    figures.record("bare_mediapipe_s", proc.reference_median, "s")
    figures.record("process / bare MediaPipe", proc.ratio, "", "<= 1.10")
    assert proc.reference_name == "bare_mediapipe_s"
    assert proc.ratio <= 1.10


@pytest.mark.bench
@pytest.mark.timeout(600)
def test_live_capture_to_target_and_arm(figures) -> None:
    res = _by_name(live_latency.run_benchmarks())
    _load(figures)
    goals = {"capture_to_target_ms": "<= 40", "capture_to_target_p99_ms": "<= 60",
             "capture_to_arm_ms": "<= 50"}
    for name, f in res.items():
        figures.record(name, f.median, f.unit, goals.get(name, ""))
    assert res["target_to_arm_ms"].median <= res["capture_to_arm_ms"].median
    assert res["capture_to_target_ms"].median <= 40.0
    assert res["capture_to_target_p99_ms"].median <= 60.0
    assert res["capture_to_arm_ms"].median <= 50.0


@pytest.mark.bench
@pytest.mark.timeout(600)
def test_daemon_startup_to_first_frame(figures) -> None:
    (f,) = startup.run_benchmarks()
    _load(figures)
    figures.record("startup_to_first_frame_s", f.median, "s", "<= 3")
    figures.record("startup_to_first_frame_max_s", f.max, "s")
    assert f.median <= 3.0
