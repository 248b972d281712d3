"""`KeywordSpotter`: audio chunks in, `VoiceEvent`s out, streaming exactly as a microphone.

Engines implement `_accept(pcm)` / `_finish()` returning `RawHit`s positioned in stream
samples (samples fed since the spotter started); this base maps them to the run clock with
the chunks' own t0, and debounces them.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from lfd_daemon.messages import VoiceEvent
from lfd_daemon.voice.clock import SampleTimeline
from lfd_daemon.voice.debounce import Debouncer, Hit
from lfd_daemon.voice.dsp import FS_HZ
from lfd_daemon.voice.keywords import KeywordSet

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RawHit:
    """An engine detection in stream samples; `source` says which result gave it."""

    spoken: str
    start_sample: float
    end_sample: float
    conf: float
    source: str = ""


class KeywordSpotter(ABC):
    """Feed 16 kHz mono int16 chunks with their run-clock t0; get events as they are found."""

    engine = ""

    def __init__(self, keywords: KeywordSet, debounce_s: float, min_conf: float) -> None:
        self.keywords = keywords
        self.timeline = SampleTimeline(FS_HZ)
        self._debounce = Debouncer(self.engine, debounce_s, min_conf)

    def feed(self, pcm: np.ndarray, t0_s: float) -> list[VoiceEvent]:
        """Process one chunk whose first sample is at run time `t0_s`."""
        return self._events(self.hits(pcm, t0_s))

    def flush(self) -> list[VoiceEvent]:
        """End of audio: whatever the engine still holds."""
        return self._events(self.final_hits())

    def hits(self, pcm: np.ndarray, t0_s: float) -> list[RawHit]:
        """`feed` before debouncing: the engine's detections in this chunk."""
        pcm = np.asarray(pcm)
        if pcm.dtype != np.int16 or pcm.ndim != 1:
            raise ValueError(f"expected 1-D int16 at {FS_HZ} Hz, got {pcm.dtype} {pcm.shape}")
        self.timeline.add(len(pcm), t0_s)
        return self._accept(pcm)

    def final_hits(self) -> list[RawHit]:
        """`flush` before debouncing."""
        return self._finish() if self.timeline.total else []

    @abstractmethod
    def _accept(self, pcm: np.ndarray) -> list[RawHit]: ...

    @abstractmethod
    def _finish(self) -> list[RawHit]: ...

    def _events(self, raw: list[RawHit]) -> list[VoiceEvent]:
        out = []
        for r in sorted(raw, key=lambda r: r.start_sample):
            hit = Hit(
                event=self.keywords.forms[r.spoken],
                spoken=r.spoken,
                t_start=self.timeline.time_at(r.start_sample),
                t_end=self.timeline.time_at(r.end_sample),
                conf=r.conf,
            )
            d = self._debounce.push(hit)
            if d.event is None:
                level = logging.INFO if d.low_conf else logging.DEBUG
                log.log(
                    level,
                    "%s: %r at %.2f s (%s) dropped: %s",
                    self.engine,
                    r.spoken,
                    hit.t_start,
                    r.source,
                    d.reason,
                )
            else:
                log.info(
                    "%s: %s (%r) at %.2f-%.2f s, conf %.2f, from %s",
                    self.engine,
                    hit.event,
                    r.spoken,
                    hit.t_start,
                    hit.t_end,
                    hit.conf,
                    r.source,
                )
                out.append(d.event)
        return out
