"""Template spotting with a user's enrollment: subsequence DTW of cepstra and their deltas
against every take.

Noise is compensated on the template side: the band energies of the noise (a low percentile
of the last `NOISE_WINDOW` frames, per band) are added to the takes' band energies before
their cepstra are taken, so clean takes are compared with noisy speech as they would sound in
that noise (additive-noise model combination, after Gales & Young's PMC, in its simplest
form). Both sides also get the same level floor, `features.REL_FLOOR_DB` below the loudest
frame of the last `LEVEL_WINDOW` (so noise that the percentile misses, such as babble, is
not compared where it lies far below the speech). Per frame, each take's best path ending
there (`dtw.SubsequenceDTW`) is scored relative to its keyword's threshold (r = distance /
threshold; r < 1 is a hit). The best hit is held until `hold_s` passes without a better
one, then reported (a word is reported about `hold_s` after it ends); a later hit
overlapping a reported one is the same word and dropped.
Confidence is 1 - r/2 (0.5 at the threshold). Any language, any keyword: no model.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.voice.dtw import SubsequenceDTW
from lfd_daemon.voice.enrollment import Enrollment
from lfd_daemon.voice.features import (
    FRAME,
    HOP,
    N_MELS,
    REL_FLOOR_DB,
    DeltaStream,
    MelStream,
    cepstra,
    with_deltas,
)
from lfd_daemon.voice.keywords import KeywordSet
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

NOISE_WINDOW = 150  # frames (1.5 s) over which the noise floor is estimated
NOISE_PERCENTILE = 10.0
NOISE_EVERY = 10  # frames between noise updates
LEVEL_WINDOW = 300  # frames (3 s) whose loudest sets the level floor
# thresholds widen by up to this factor as the noise rises from WIDEN_FROM_DB to WIDEN_TO_DB
# below the loudest frame: 0.9 → 1.2 × the takes' spread (chosen on the tuning part)
WIDEN_BY, WIDEN_FROM_DB, WIDEN_TO_DB = 4 / 3, 40.0, 30.0


def widening(noise: float, level: float) -> float:
    """The threshold factor for a mean band noise energy under speech of loudest `level`:
    above the level floor, noise lifts every distance, the keyword's too."""
    below_db = 10 * np.log10(max(level, 1e-12) / max(noise, 1e-12))
    x = np.clip((WIDEN_FROM_DB - below_db) / (WIDEN_FROM_DB - WIDEN_TO_DB), 0.0, 1.0)
    return float(1.0 + (WIDEN_BY - 1.0) * x)


class EnrolledSpotter(KeywordSpotter):
    engine = "enrolled"

    def __init__(self, enrollment: Enrollment, debounce_s: float, min_conf: float,
                 hold_s: float = 0.1) -> None:
        super().__init__(KeywordSet(dict(enrollment.forms), enrollment.language), debounce_s,
                         min_conf)
        self._forms = [f for f, _ in enrollment.templates]
        self._thr = np.array([enrollment.thresholds[f] for f in self._forms])
        self._mel_t = np.concatenate([t for _, t in enrollment.templates])
        self._dtw = SubsequenceDTW([with_deltas(cepstra(t)) for _, t in enrollment.templates])
        self._mf = MelStream()
        self._deltas = DeltaStream()
        self._ring = np.zeros((NOISE_WINDOW, N_MELS))
        self._level = np.zeros(LEVEL_WINDOW)  # mean band energy per frame
        self._n = 0  # mel frames seen
        self._hold = max(int(round(hold_s * 100)), 1)
        self._cand: tuple[float, int, int, int] | None = None  # r, template, start, end frame
        self._last_end = -1  # end frame of the last reported word

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        out = []
        mels = self._mf.feed(pcm)
        for a in range(0, len(mels), NOISE_EVERY):
            out += self._frames(mels[a : a + NOISE_EVERY])
        return out

    def _frames(self, mels: np.ndarray) -> list[RawHit]:
        n0, self._n = self._n, self._n + len(mels)
        self._ring[np.arange(n0, self._n) % NOISE_WINDOW] = mels
        self._level[np.arange(n0, self._n) % LEVEL_WINDOW] = mels.mean(axis=1)
        noise = np.percentile(self._ring[: min(self._n, NOISE_WINDOW)], NOISE_PERCENTILE,
                              axis=0)
        level = float(self._level.max())
        floor = level * 10 ** (-REL_FLOOR_DB / 10)
        self._dtw.retemplate(with_deltas(cepstra(self._mel_t + noise + floor), self._dtw.lengths))
        t0 = self._dtw.t
        scores, starts = self._dtw.feed(self._deltas.feed(cepstra(mels + floor)))
        rel = scores / (self._thr * widening(float(noise.mean()), level))
        best = np.argmin(rel, axis=1)
        out = []
        for i, k in enumerate(best):
            t = t0 + i
            r = float(rel[i, k])
            if r < 1.0 and starts[i, k] > self._last_end and (
                    self._cand is None or r < self._cand[0]):
                self._cand = (r, int(k), int(starts[i, k]), t)
            if self._cand is not None and t - self._cand[3] >= self._hold:
                out.append(self._report())
        return out

    def _finish(self) -> list[RawHit]:
        return [self._report()] if self._cand is not None else []

    def _report(self) -> RawHit:
        assert self._cand is not None
        r, k, a, b = self._cand
        self._cand, self._last_end = None, b
        return RawHit(self._forms[k], a * HOP, b * HOP + FRAME, max(0.0, 1.0 - r / 2),
                      f"take {k} at r = {r:.2f}")
