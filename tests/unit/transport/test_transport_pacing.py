"""Wall-clock pacing in batches: on time, catch-up after a hiccup, skip after a stall."""

from __future__ import annotations

import numpy as np

from lfd_daemon.transport.pacing import Pacer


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
