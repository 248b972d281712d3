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


def test_keyphrases_one_per_pronunciation_and_config_errors() -> None:
    import pytest

    from lfd_daemon.errors import ConfigError
    from lfd_daemon.voice.engine_pocketsphinx import keyphrases

    ks = keyphrases(["grasp", "let go"], {"grasp(2)": 1e-5, "let go": 1e-30},
                    {"grasp": ["g r aa s p"]})
    assert [(k.name, k.token, k.phones, k.threshold) for k in ks] == [
        ("grasp", "grasp", ("G R AE S P",), 1e-20), ("grasp(2)", "grasp_2", ("G R AA S P",), 1e-5),
        ("let go", "let go", ("L EH T", "G OW"), 1e-30)]
    with pytest.raises(ConfigError, match="grasp\\(3\\)"):
        keyphrases(["grasp"], {"grasp(3)": 1e-5}, {"grasp": ["G R AA S P"]})
    with pytest.raises(ConfigError, match="'G R XX S P' is not a sequence"):
        keyphrases(["grasp"], {}, {"grasp": ["G R XX S P"]})
    with pytest.raises(ConfigError, match="no pronunciation for 'zzgrasp'"):
        keyphrases(["zzgrasp"], {}, {})


def test_multi_word_form_is_one_keyphrase() -> None:
    from lfd_daemon.voice.engine_pocketsphinx import KwsDecoder

    sp = splice([synthesize(t, "en-us", 140) for t in ("now", "let go", "of it")], [0.1, 0.1],
                lead_s=1.0)
    pcm = add_noise(np.concatenate([sp.pcm, np.zeros(FS_HZ, np.int16)]), 30.0,
                    np.random.default_rng(2))  # digital silence upsets the live CMN
    dec = KwsDecoder([("let go", ("L EH T", "G OW"), 1e-30)])
    dets = [d for i in range(0, len(pcm), 1600) for d in dec.process(pcm[i : i + 1600])]
    dets += dec.restart()
    assert [d.token for d in dets] == ["let go"]
    assert abs(dets[0].start_sample / FS_HZ - sp.starts_s[1]) <= 0.15
