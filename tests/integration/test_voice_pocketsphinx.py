"""pocketsphinx on English espeak-ng speech: several voices and speeds, the keywords inside
sentences, pink noise at 10-20 dB SNR (DESIGN.md, Voice; issue 4).

Thresholds are chosen on seeded tuning sets and evaluated on a separate seeded set of 40
keyword instances, with 60 s of neutral speech for false events. The synthesized corpora
and the tuning sweep are made once per test session.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lfd_daemon.config import Config, VoiceConfig
from lfd_daemon.voice.calibrate import LabelledSet, choose_thresholds, outcome
from lfd_daemon.voice.corpus import CONFUSABLE, VOICES, Corpus, keyword_corpus, neutral_corpus
from lfd_daemon.voice.corpus import score as score_events
from lfd_daemon.voice.dsp import FS_HZ, add_noise
from lfd_daemon.voice.engine_pocketsphinx import gated, keyphrases, sweep
from lfd_daemon.voice.speech import synthesize
from lfd_daemon.voice.stream import keyword_set, make_spotter, spot

TUNE_SEEDS = (101, 102)
EVAL_SEED = 301
N_INSTANCES = 40
NEUTRAL_S = 60.0
SWEEP = tuple(10.0 ** -e for e in (1, 2, 3, 5, 10, 15, 20, 25, 30, 35, 40))


def _voice_cfg(**kw) -> VoiceConfig:
    return dataclasses.replace(Config().voice, **kw)


def _forms(vc: VoiceConfig) -> dict[str, str]:
    return dict(keyword_set(vc).forms)


@pytest.fixture(scope="session")
def tune_sets() -> list[LabelledSet]:
    vc = _voice_cfg()
    phrases = keyphrases(list(_forms(vc)), {}, vc.pocketsphinx_pronunciations)
    sets = []
    for seed in TUNE_SEEDS:
        kw = keyword_corpus(seed, N_INSTANCES, _forms(vc))
        neutral = neutral_corpus(seed + 1000, NEUTRAL_S)
        sets.append(LabelledSet(
            tuple((i.event, i.onset_s) for i in kw.instances),
            gated(sweep(kw.pcm, phrases, SWEEP), phrases, vc.pocketsphinx_min_duration_s,
                  vc.pocketsphinx_min_prob),
            gated(sweep(neutral.pcm, phrases, SWEEP), phrases,
                  vc.pocketsphinx_min_duration_s, vc.pocketsphinx_min_prob)))
    return sets


@pytest.fixture(scope="session")
def eval_set() -> tuple[Corpus, Corpus]:
    forms = _forms(_voice_cfg())
    return keyword_corpus(EVAL_SEED, N_INSTANCES, forms), neutral_corpus(EVAL_SEED + 1000,
                                                                          NEUTRAL_S)


def _events(vc: VoiceConfig, pcm: np.ndarray) -> list:
    n = int(0.1 * FS_HZ)
    chunks = ((pcm[i : i + n], i / FS_HZ) for i in range(0, len(pcm), n))
    return list(spot(make_spotter(vc, "pocketsphinx"), chunks))


def _evaluate(vc: VoiceConfig, eval_set, figures, label: str) -> None:
    kw, neutral = eval_set
    assert len(kw.instances) >= 40 and neutral.duration_s >= 60.0
    assert len({i.voice for i in kw.instances}) >= 5
    assert len({i.speed_wpm for i in kw.instances}) >= 10
    events = _events(vc, kw.pcm)
    missed, false, err = score_events([(e.word, e.t_start) for e in events], kw.instances,
                                      0.25)
    found = 1.0 - len(missed) / len(kw.instances)
    neutral_events = _events(vc, neutral.pcm)
    figures.record(f"{label}: found within ±0.25 s", 100 * found, "%", "≥ 95")
    figures.record(f"{label}: false events in 60 s neutral", len(neutral_events), "", "0")
    figures.record(f"{label}: false events in keyword speech", len(false), "")
    figures.record(f"{label}: onset error |.| p95", float(np.percentile(np.abs(err), 95)), "s")
    why = [(m.event, m.voice, m.speed_wpm) for m in missed]
    assert found >= 0.95, f"missed {why}"
    assert neutral_events == [], neutral_events


def test_thresholds_chosen_on_tuning_sets_hold_on_a_separate_set(tune_sets, eval_set,
                                                                  figures) -> None:
    vc = _voice_cfg()
    event_of = {k.name: k.form for k in
                keyphrases(list(_forms(vc)), {}, vc.pocketsphinx_pronunciations)}
    event_of = {n: _forms(vc)[f] for n, f in event_of.items()}
    chosen = choose_thresholds(tune_sets, event_of, SWEEP)
    tuned = outcome(tune_sets, chosen, event_of, 0.25, vc.debounce_s)
    figures.record("tuning sets: found", 100 * tuned.found / tuned.total, "%")
    for name, thr in sorted(chosen.items()):
        figures.record(f"chosen threshold {name}", thr, "")
    figures.record("tuning sets: false events", tuned.false_neutral + tuned.false_keyword, "")
    _evaluate(dataclasses.replace(vc, pocketsphinx_thresholds=chosen), eval_set, figures,
              "eval, thresholds tuned here")


def test_default_config_thresholds(eval_set, figures) -> None:
    """The shipped thresholds (calibrated the same way on other seeds) on the same set."""
    _evaluate(_voice_cfg(), eval_set, figures, "eval, default config")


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
