"""`ConfirmedSpotter`'s decisions on scripted engines (the real engines: test_voice_vosk.py)."""

from __future__ import annotations

import numpy as np

from lfd_daemon.voice.confirm import WAIT_S, ConfirmedSpotter
from lfd_daemon.voice.dsp import FS_HZ
from lfd_daemon.voice.keywords import KeywordSet
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

CHUNK = FS_HZ // 10


class Scripted(KeywordSpotter):
    """Reports hit (spoken, start s, end s) in the chunk that ends at or after `at_s`."""

    engine = "scripted"

    def __init__(self, forms: dict[str, str], script: list[tuple[float, str, float, float]],
                 at_end: tuple[tuple[str, float, float], ...] = ()) -> None:
        super().__init__(KeywordSet(forms, "en"), 1.0, 0.0)
        self.script, self.at_end = sorted(script), at_end

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        now = self.timeline.total / FS_HZ
        due = [s for s in self.script if s[0] <= now + 1e-9]
        self.script = [s for s in self.script if s not in due]
        return [RawHit(w, a * FS_HZ, b * FS_HZ, 1.0) for _, w, a, b in due]

    def _finish(self) -> list[RawHit]:
        return [RawHit(w, a * FS_HZ, b * FS_HZ, 1.0) for w, a, b in self.at_end]


MODEL = {"grasp": "grasp", "release": "release", "undo": "undo"}
TAKES = {"grasp": "grasp", "release": "release"}  # the enrollment has no "undo"


def _run(primary: Scripted, judge: Scripted, seconds: float = 8.0):
    sp = ConfirmedSpotter(primary, judge, 1.0, 0.0)
    out = []
    for k in range(int(seconds * 10)):
        out += [(round(k / 10 + 0.1, 1), e.word, e.t_start)
                for e in sp.feed(np.zeros(CHUNK, np.int16), 100.0 + k / 10)]
    return sp, out, sp.flush()


def test_a_keyword_both_engines_hear_is_kept_at_the_later_report() -> None:
    primary = Scripted(MODEL, [(1.3, "grasp", 0.8, 1.1), (3.0, "release", 2.5, 2.8)])
    judge = Scripted(TAKES, [(1.2, "grasp", 0.85, 1.05), (3.2, "release", 2.6, 2.9)])
    sp, out, tail = _run(primary, judge)
    # on the run clock (chunk k starts at 100 + k/10); release waits for the enrollment
    assert out == [(1.3, "grasp", 100.8), (3.2, "release", 102.5)] and not tail
    assert sp.engine == "scripted+enrolled" and sp.dropped == 0


def test_a_keyword_the_enrollment_does_not_hear_is_dropped_once_it_has_listened() -> None:
    primary = Scripted(MODEL, [(1.3, "grasp", 0.8, 1.1), (4.0, "release", 3.5, 3.8)])
    judge = Scripted(TAKES, [(4.0, "grasp", 3.5, 3.8)])  # another word there
    sp, out, tail = _run(primary, judge)
    assert out == [] and tail == [] and sp.dropped == 2
    # dropped as soon as the enrollment has heard WAIT_S past the word, not at the end
    sp = ConfirmedSpotter(Scripted(MODEL, [(1.3, "grasp", 0.8, 1.1)]), Scripted(TAKES, []),
                          1.0, 0.0)
    for k in range(int(round((1.1 + WAIT_S) * 10))):
        sp.feed(np.zeros(CHUNK, np.int16), k / 10)
        assert sp.dropped == 0
    sp.feed(np.zeros(CHUNK, np.int16), 9.9)
    assert sp.dropped == 1


def test_events_without_takes_pass_and_the_end_decides_what_waits() -> None:
    primary = Scripted(MODEL, [(2.0, "undo", 1.5, 1.8)], at_end=(("grasp", 7.7, 7.95),))
    judge = Scripted(TAKES, [], at_end=(("grasp", 7.75, 7.9),))
    sp, out, tail = _run(primary, judge)
    assert out == [(2.0, "undo", 101.5)]
    assert [(e.word, e.t_start) for e in tail] == [("grasp", 107.7)]
    primary = Scripted(MODEL, [], at_end=(("release", 7.7, 7.95),))
    sp, out, tail = _run(primary, Scripted(TAKES, []))
    assert out == tail == [] and sp.dropped == 1
