"""`LeastDelay`: the clock offset of robot states, robust to bursts and following a drift."""

from __future__ import annotations

import numpy as np

from lfd_daemon.daemon.live import LeastDelay


def test_bursts_do_not_count_and_a_drift_is_followed():
    rng = np.random.default_rng(3)
    est = LeastDelay(1.0)
    t = np.arange(0, 10, 0.004)  # 250 Hz stamps on a clock 10 % slow: the offset grows
    true = 5.0 + 0.1 * t
    delay = np.where(rng.random(t.size) < 0.3, rng.uniform(0, 0.12, t.size), 0.0005)
    errs = []
    for ti, oi, di in zip(t, true, delay, strict=True):
        est.add(ti, oi + di)
        errs.append(est.value - oi)
    errs = np.array(errs[250:])  # after the first window
    assert errs.max() < 0.001  # never the late deliveries of a burst
    assert errs.min() > -0.1 * 1.0 - 1e-9  # at most the drift over one window behind
    naive = np.minimum.accumulate(true + delay) - true  # the least delay ever: drifts away
    assert naive[-1] < -0.9
