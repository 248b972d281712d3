"""Whether the robot's states still arrive (pure): the link is lost once no state came for
`lost_after_s` and back at the next state; losses and the time without states are counted."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lfd_daemon.contracts import LinkFigures


@dataclass
class LinkWatch:
    lost_after_s: float
    up: bool = False  # no state yet: not up, and nothing lost either
    lost: int = 0
    gaps_s: float = 0.0  # seconds without states of the losses that have ended
    last_gap_s: float | None = None
    t_last: float = math.nan  # receive time of the newest state

    def state(self, t: float) -> float | None:
        """A state received at `t`; the gap it ends when the link was lost (also a gap that
        ended before `poll` saw it)."""
        gap = t - self.t_last
        self.t_last = t
        if not gap > self.lost_after_s:  # also the first state (nan)
            self.up = True
            return None
        if self.up:
            self.lost += 1
        self.up = True
        self.gaps_s += gap
        self.last_gap_s = gap
        return gap

    def poll(self, t: float) -> bool:
        """Whether the link has just been found lost at `t` (once per loss)."""
        if self.up and t - self.t_last > self.lost_after_s:
            self.up = False
            self.lost += 1
            return True
        return False

    def figures(self, t: float) -> LinkFigures:
        """At `t`: a loss still going on counts up to now."""
        ongoing = t - self.t_last if self.lost and not self.up else 0.0
        return LinkFigures(self.up, self.lost, self.gaps_s + ongoing, self.last_gap_s)
