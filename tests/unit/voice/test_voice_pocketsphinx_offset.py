"""pocketsphinx segment frames count from the current utterance: the spotter adds its start."""

from __future__ import annotations

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.voice.dsp import FS_HZ, add_noise
from lfd_daemon.voice.speech import splice, synthesize
from lfd_daemon.voice.stream import make_spotter


def test_onsets_stay_on_the_run_clock_across_utterances() -> None:
    sp = splice([synthesize(t, "en-us", 150) for t in ("now", "release", "it")], [0.08, 0.08],
                lead_s=1.0)
    pcm = add_noise(np.concatenate([sp.pcm, np.zeros(FS_HZ, np.int16)]), 25.0,
                    np.random.default_rng(1))
    spotter = make_spotter(Config().voice, "pocketsphinx")
    n = FS_HZ // 10
    onsets = []
    for rep, t0 in enumerate((50.0, 70.0, 90.0)):  # three utterances, re-anchored clock
        evs = [e for i in range(0, len(pcm), n) for e in spotter.feed(pcm[i : i + n],
                                                                      t0 + i / FS_HZ)]
        evs += spotter.flush()  # ends the utterance; the next one counts from zero
        assert [e.word for e in evs] == ["release"], rep
        onsets.append(evs[0].t - t0)
    assert np.ptp(onsets) < 0.05 and abs(onsets[0] - sp.starts_s[1]) <= 0.1
