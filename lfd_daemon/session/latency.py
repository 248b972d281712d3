"""Per-stage wall times of a session, in a window so a daemon's memory stays flat."""

from __future__ import annotations

from collections import deque

import numpy as np

from lfd_daemon.contracts import LatencyStats

LATENCY_WINDOW = 3000  # newest samples per stage the percentiles are taken over


class Latencies:
    def __init__(self) -> None:
        self.ms: dict[str, deque[float]] = {}

    def add(self, stage: str, dt_s: float) -> None:
        self.ms.setdefault(stage, deque(maxlen=LATENCY_WINDOW)).append(dt_s * 1e3)

    def p50_ms(self, stage: str) -> float | None:
        v = self.ms.get(stage)
        return float(np.percentile(v, 50)) if v else None

    def summary(self) -> dict[str, LatencyStats]:
        return {k: LatencyStats(float(np.percentile(v, 50)), float(np.percentile(v, 99)))
                for k, v in self.ms.items() if v}
