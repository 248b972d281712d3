"""Wall-clock pacing in batches: on time, catch-up after a hiccup, skip after a stall."""

from __future__ import annotations

import numpy as np

from lfd_daemon.transport.pacing import Pacer, TokenBucket


def _drive(pacer: Pacer, wall: np.ndarray) -> None:
    for now in wall:
        pacer.ran(pacer.due(float(now)))


def test_steps_track_the_wall_clock() -> None:
    p = Pacer(0.001, t0_s=100.0, batch=2, max_batch=5)
    assert p.due(100.0005) == 0
    assert abs(p.wake_at() - 100.002) < 1e-9
    _drive(p, 100.0 + np.arange(0, 2.0, 0.0013))
    assert 2.0 - 0.0013 - 2 * 0.001 <= p.sim_time_s <= 2.0  # within one batch of the last tick
    assert p.skipped == 0


def test_hiccup_is_caught_up_in_bounded_batches() -> None:
    p = Pacer(0.001, t0_s=0.0, batch=2, max_batch=5, max_lag_s=0.1)
    assert p.due(0.05) == 5  # 50 steps behind: 5 at a time, messages in between
    _drive(p, np.full(20, 0.05))
    assert p.steps == 50 and p.skipped == 0


def test_stall_is_skipped_and_counted() -> None:
    p = Pacer(0.001, t0_s=0.0, batch=2, max_batch=5, max_lag_s=0.1)
    _drive(p, np.linspace(0.0, 0.2, 100))
    _drive(p, np.full(3, 1.2))  # a 1 s stall
    assert p.skipped > 900
    assert p.steps + p.skipped == 1200
    assert p.sim_time_s / 1.2 < 0.3  # the real-time factor shows the stall


def test_token_bucket_passes_its_rate_and_burst_and_no_more() -> None:
    b = TokenBucket(rate_hz=1000.0, burst=10.0)
    assert sum(b.take(0.0) for _ in range(50)) == 10  # the burst, at once
    # then one per ms: 100 ms of a 100 kHz flood passes 100 (99 by rounding)
    assert 99 <= sum(b.take(1e-5 * i) for i in range(1, 10_001)) <= 100
    assert b.take(1.0)  # refilled after a pause, up to the burst
    assert sum(b.take(1.0) for _ in range(50)) == 9
