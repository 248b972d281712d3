"""Whether the robot's states still arrive, and whether it follows our targets (pure): the
link is lost once no state came for `lost_after_s` and back at the next state; losses and the
time without states are counted, and so are the stretches in which the robot followed
another daemon's stream."""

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


@dataclass(frozen=True)
class StreamChange:
    """The robot was just found following another stream (`began`), or no longer; `s`: how
    long it had been (the grace included)."""

    began: bool
    s: float


@dataclass
class StreamWatch:
    """Whether the robot follows this daemon's targets (pure). The sim echoes the stream id of
    the target it follows; another one, for `after_s` while this daemon sends, means another
    daemon drives the robot and this one's targets are dropped. (A sim that has just started,
    or has just lost another stream, echoes the old id until it adopts ours, within a target
    period: hence the grace.)"""

    after_s: float
    on: bool = False  # another stream is followed now
    times: int = 0
    ended_s: float = 0.0  # the stretches that have ended
    t_since: float = math.nan  # first state of the current stretch echoing another stream

    def state(self, ours: bool, t_sent: float, t: float) -> StreamChange | None:
        """A state received at `t`, echoing our stream (`ours`) or not; our newest target
        was sent at `t_sent` (same clock)."""
        if t - t_sent < self.after_s and not ours:
            if math.isnan(self.t_since):
                self.t_since = t
            if not self.on and t - self.t_since >= self.after_s:
                self.on = True
                self.times += 1
                return StreamChange(True, t - self.t_since)
            return None
        since, self.t_since = self.t_since, math.nan
        if self.on:
            self.on = False
            self.ended_s += t - since
            return StreamChange(False, t - since)
        return None

    def figures(self, t: float) -> tuple[int, float]:
        """Stretches and their seconds at `t`, one still going on counted up to now."""
        return self.times, self.ended_s + (t - self.t_since if self.on else 0.0)
