"""A second opinion: a model engine's keywords (Vosk, pocketsphinx) kept only where the user's
enrollment hears the same keyword in the same stretch of audio.

Both engines hear every chunk. A model engine's hit waits until the enrolled engine has
heard `WAIT_S` past its end: it is kept when an enrolled hit of the same event overlaps it
(within `SLACK_S`), else dropped and logged. The enrolled engine decides at its own
thresholds, so nothing here is tuned. Events the enrollment has no takes for pass unjudged.
A keyword is reported when the model engine reports it, unless the enrolled engine is later.
"""

from __future__ import annotations

import logging

import numpy as np

from lfd_daemon.voice.dsp import FS_HZ
from lfd_daemon.voice.engine_enrolled import EnrolledSpotter
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

log = logging.getLogger(__name__)
WAIT_S = 0.4  # the enrolled engine reports a word about 0.12 s after its end
SLACK_S = 0.2  # how far apart the two engines may place the same word
KEEP_S = 10.0  # enrolled hits kept for hits the model engine reports late


class ConfirmedSpotter(KeywordSpotter):
    def __init__(self, primary: KeywordSpotter, judge: EnrolledSpotter, debounce_s: float,
                 min_conf: float) -> None:
        self.engine = f"{primary.engine}+enrolled"
        super().__init__(primary.keywords, debounce_s, min_conf)
        self.primary, self.judge = primary, judge
        self._judged = set(judge.keywords.forms.values())
        self._pending: list[RawHit] = []
        self._heard: list[tuple[str, float, float]] = []  # enrolled: event, start, end sample
        self.dropped = 0

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        t0 = self.timeline.time_at(self.timeline.total - len(pcm))
        self._pending += self.primary.hits(pcm, t0)
        self._hear(self.judge.hits(pcm, t0))
        return self._decide(final=False)

    def _finish(self) -> list[RawHit]:
        self._pending += self.primary.final_hits()
        self._hear(self.judge.final_hits())
        return self._decide(final=True)

    def _hear(self, hits: list[RawHit]) -> None:
        now = self.timeline.total
        self._heard = [h for h in self._heard if h[2] > now - KEEP_S * FS_HZ]
        self._heard += [(self.judge.keywords.forms[h.spoken], h.start_sample, h.end_sample)
                        for h in hits]

    def _decide(self, final: bool) -> list[RawHit]:
        out, waiting = [], []
        slack, heard_to = SLACK_S * FS_HZ, self.timeline.total
        for h in self._pending:
            event = self.keywords.forms[h.spoken]
            if event not in self._judged or any(
                    e == event and a < h.end_sample + slack and b > h.start_sample - slack
                    for e, a, b in self._heard):
                out.append(h)
            elif final or heard_to > h.end_sample + WAIT_S * FS_HZ:
                self.dropped += 1
                log.info("%s: %r at %.2f s dropped: the enrollment did not hear it",
                         self.engine, h.spoken, self.timeline.time_at(h.start_sample))
            else:
                waiting.append(h)
        self._pending = waiting
        return out
