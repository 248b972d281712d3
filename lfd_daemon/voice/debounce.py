"""Debouncing keyword hits into events: pure, time is in the hits.

An event is emitted once and never revised. A hit of event E is the same event as the last
one emitted for E when its onset is within `window_s` of that event's onset or overlaps its
extent; such hits, and hits below `min_conf`, are dropped with a reason for the log.
"""

from __future__ import annotations

from dataclasses import dataclass

from lfd_daemon.messages import VoiceEvent


@dataclass(frozen=True)
class Hit:
    """One engine detection of a spoken form, already on the run clock."""

    event: str
    spoken: str
    t_start: float
    t_end: float
    conf: float


@dataclass(frozen=True)
class Decision:
    """What happened to a hit: an event, or why it was dropped."""

    event: VoiceEvent | None
    reason: str = ""
    low_conf: bool = False


class Debouncer:
    """Turns hits (in any order of arrival, e.g. partial then final) into events."""

    def __init__(self, engine: str, window_s: float, min_conf: float) -> None:
        self.engine = engine
        self.window_s = window_s
        self.min_conf = min_conf
        self._last: dict[str, VoiceEvent] = {}

    def push(self, hit: Hit) -> Decision:
        if hit.conf < self.min_conf:
            return Decision(None, f"confidence {hit.conf:.2f} < {self.min_conf:.2f}", True)
        last = self._last.get(hit.event)
        if last is not None:
            near = abs(hit.t_start - last.t_start) < self.window_s
            overlaps = hit.t_start <= last.t_end and hit.t_end >= last.t_start
            if near or overlaps:
                return Decision(None, f"repeat of the {last.word!r} at {last.t_start:.2f} s")
        ev = VoiceEvent(
            word=hit.event,
            t_start=hit.t_start,
            t_end=hit.t_end,
            t=hit.t_start,
            conf=hit.conf,
            engine=self.engine,
            spoken=hit.spoken,
        )
        self._last[hit.event] = ev
        return Decision(ev)
