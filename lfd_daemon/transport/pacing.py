"""Pacing a fixed-step simulation to a wall clock, in small batches (pure: time is an argument).

Sleeping for every 1 ms step would cost more in wake-ups than the step itself, so the loop
sleeps until `batch` steps are due and then runs them. A loop that falls behind catches up
`max_batch` steps at a time (new messages are taken between batches); once it is more than
`max_lag_s` behind, the missing steps are skipped and counted, so the sim never runs in fast
forward after a stall and the real-time factor it reports is honest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Pacer:
    dt_s: float
    t0_s: float  # wall time of step 0
    batch: int = 2
    max_batch: int = 5
    max_lag_s: float = 0.1
    steps: int = 0  # steps run
    skipped: int = 0  # steps given up after a stall

    def due(self, now_s: float) -> int:
        """Steps to run now (0: sleep until `wake_at()`)."""
        behind = math.floor((now_s - self.t0_s) / self.dt_s + 1e-9) - self.steps - self.skipped
        if behind * self.dt_s > self.max_lag_s:
            self.skipped += behind - self.max_batch
            behind = self.max_batch
        if behind < self.batch:
            return 0
        return min(behind, self.max_batch)

    def ran(self, n: int) -> None:
        self.steps += n

    def wake_at(self) -> float:
        """Wall time when the next batch is due."""
        return self.t0_s + (self.steps + self.skipped + self.batch) * self.dt_s

    @property
    def sim_time_s(self) -> float:
        return self.steps * self.dt_s


@dataclass
class TokenBucket:
    """At most `rate_hz` events a second on average, `burst` at once (pure: time is an argument).

    Starts full; `take` spends a token when one is there."""

    rate_hz: float
    burst: float
    tokens: float = math.nan
    t_last_s: float = math.nan

    def take(self, now_s: float) -> bool:
        if math.isnan(self.tokens):
            self.tokens = self.burst
        else:
            self.tokens = min(self.burst, self.tokens + (now_s - self.t_last_s) * self.rate_hz)
        self.t_last_s = now_s
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True
