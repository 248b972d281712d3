"""Per-stage wall times of a session, in a window so a daemon's memory stays flat.

The daemon adds from the event loop and from its recording thread, and reads from the loop,
so each access holds a lock (a deque cannot be read while another thread appends)."""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from lfd_daemon.contracts import LatencyStats

LATENCY_WINDOW = 3000  # newest samples per stage the percentiles are taken over


class Latencies:
    def __init__(self) -> None:
        self._ms: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def add(self, stage: str, dt_s: float) -> None:
        with self._lock:
            self._ms.setdefault(stage, deque(maxlen=LATENCY_WINDOW)).append(dt_s * 1e3)

    def samples_ms(self, stage: str) -> list[float]:
        """The stage's samples in the window, oldest first (empty when none)."""
        with self._lock:
            return list(self._ms.get(stage, ()))

    def percentile_ms(self, stage: str, q: float) -> float | None:
        v = self.samples_ms(stage)
        return float(np.percentile(v, q)) if v else None

    def p50_ms(self, stage: str) -> float | None:
        return self.percentile_ms(stage, 50)

    def summary(self) -> dict[str, LatencyStats]:
        with self._lock:
            ms = {k: list(v) for k, v in self._ms.items() if v}
        return {k: LatencyStats(float(np.percentile(v, 50)), float(np.percentile(v, 99)))
                for k, v in ms.items()}
