"""pocketsphinx on English espeak-ng look-alikes of the keywords (DESIGN.md, Voice; issue 4).

Recall, onsets and false events of the shipped thresholds are measured on the evaluation
part of the speech grid (test_voice_grid.py); the thresholds are chosen on its tuning part.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfd_daemon.config import Config, VoiceConfig
from lfd_daemon.voice.corpus import CONFUSABLE, VOICES
from lfd_daemon.voice.dsp import FS_HZ, add_noise
from lfd_daemon.voice.speech import synthesize
from lfd_daemon.voice.stream import make_spotter, spot


def _voice_cfg(**kw) -> VoiceConfig:
    return dataclasses.replace(Config().voice, **kw)


def _events(vc: VoiceConfig, pcm: np.ndarray) -> list:
    n = int(0.1 * FS_HZ)
    chunks = ((pcm[i : i + n], i / FS_HZ) for i in range(0, len(pcm), n))
    return list(spot(make_spotter(vc, "pocketsphinx"), chunks))


def test_confusable_words(figures) -> None:
    """Look-alikes of the keywords, in three voices each, at 15 dB SNR: what comes out.

    Measured: no "grasp" for grass, glass, grassy, crab; "release" for "relief" (near-homophone
    R IH L IY F), and of course for "released".
    """
    vc = _voice_cfg()
    rng = np.random.default_rng(9)
    heard: dict[str, list[str]] = {}
    for sentence in CONFUSABLE:
        pcm = np.concatenate([np.zeros(FS_HZ // 2, np.int16)]
                             + [np.concatenate([synthesize(sentence, v, 160),
                                                np.zeros(FS_HZ, np.int16)])
                                for v in VOICES[:3]])
        heard[sentence] = [e.word for e in _events(vc, add_noise(pcm, 15.0, rng))]
        figures.record(f"confusable {sentence!r}: events in 3 voices", len(heard[sentence]), "")
    for sentence in ("the grass is green", "the glass is full", "a grassy hill",
                     "a crab on the sand"):
        assert "grasp" not in heard[sentence], sentence
    assert heard["he was released"].count("release") >= 2
