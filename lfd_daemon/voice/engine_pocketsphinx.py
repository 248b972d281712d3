"""pocketsphinx keyword search (kws) with the wheel's US-English acoustic model.

A small dictionary holds only the keywords' words: their CMUdict pronunciations plus the
variants listed here (British "grasp", and the reduced first vowel of "release", which
CMUdict lacks). kws builds each keyphrase from its words' first pronunciation only, so every
pronunciation of a single-word form becomes a keyphrase of its own (dictionary word
`grasp_2` for `grasp(2)`). Each has its own detection threshold (config
`voice.pocketsphinx_thresholds`, keyed by form or `form(n)`; smaller = more permissive).

One utterance spans the whole stream: kws keeps appending detections, which are reported
once each, and its search state stays constant in size (measured: flat memory over 10 min).
Restarting the utterance after each detection, as pocketsphinx's examples do, cuts words in
progress and lost true keywords after false ones. Segment frames count from the utterance
start, which is added.
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from lfd_daemon.errors import ConfigError
from lfd_daemon.voice.keywords import KeywordSet
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

log = logging.getLogger(__name__)

EXTRA_PRONUNCIATIONS: dict[str, tuple[str, ...]] = {
    "grasp": ("G R AA S P",),  # British /ɡrɑːsp/
    "release": ("R IH L IY S",),  # /rɪˈliːs/, the usual unstressed first vowel
}
DEFAULT_THRESHOLD = 1e-40  # found both keywords in espeak-ng speech (issue 4)
SAMPLES_PER_FRAME = 160  # pocketsphinx frate 100 at 16 kHz


@cache
def _cmudict() -> dict[str, tuple[str, ...]]:
    from pocketsphinx import get_model_path

    prons: dict[str, list[str]] = {}
    with open(Path(get_model_path()) / "en-us" / "cmudict-en-us.dict", encoding="utf-8") as f:
        for line in f:
            word, _, phones = line.strip().partition(" ")
            prons.setdefault(word.split("(")[0], []).append(phones.strip())
    return {w: tuple(p) for w, p in prons.items()}


def pronunciations(words: set[str]) -> dict[str, tuple[str, ...]]:
    """Every pronunciation of each word; ConfigError naming the words the model can't say."""
    cmu = _cmudict()
    out, missing = {}, []
    for w in sorted(words):
        p = tuple(dict.fromkeys(cmu.get(w, ()) + EXTRA_PRONUNCIATIONS.get(w, ())))
        if p:
            out[w] = p
        else:
            missing.append(w)
    if missing:
        raise ConfigError(
            f"pocketsphinx: no pronunciation for {', '.join(map(repr, missing))} in its "
            "US-English dictionary; choose other voice.keywords spoken forms"
        )
    return out


@dataclass(frozen=True)
class Keyphrase:
    """One kws entry: a spoken form in one pronunciation, with its threshold."""

    name: str  # the config key: "grasp", "grasp(2)", "let go"
    form: str
    token: str  # its dictionary word(s): "grasp", "grasp_2", "let go"
    phones: tuple[str, ...]  # one pronunciation per word of the token
    threshold: float


def keyphrases(forms: Sequence[str], thresholds: Mapping[str, float]) -> list[Keyphrase]:
    """Every pronunciation variant of each form; threshold from `form(n)`, `form` or default."""
    prons = pronunciations({w for f in forms for w in f.split()})
    unknown = set(thresholds) - {f for f in forms} - {
        f"{f}({i + 1})" for f in forms if " " not in f for i in range(len(prons[f]))}
    if unknown:
        raise ConfigError(f"voice.pocketsphinx_thresholds: {', '.join(sorted(unknown))} "
                          f"match no spoken form or pronunciation of {', '.join(forms)}")
    out = []
    for f in forms:
        words = f.split()
        if len(words) > 1:
            out.append(Keyphrase(f, f, f, tuple(prons[w][0] for w in words),
                                 thresholds.get(f, DEFAULT_THRESHOLD)))
            continue
        for i, ph in enumerate(prons[f]):
            name = f if i == 0 else f"{f}({i + 1})"
            thr = thresholds.get(f"{f}({i + 1})", thresholds.get(f, DEFAULT_THRESHOLD))
            out.append(Keyphrase(name, f, f if i == 0 else f"{f}_{i + 1}", (ph,), thr))
    return out


class PocketsphinxSpotter(KeywordSpotter):
    engine = "pocketsphinx"

    def __init__(
        self,
        keywords: KeywordSet,
        thresholds: Mapping[str, float],
        debounce_s: float,
        min_conf: float,
    ) -> None:
        super().__init__(keywords, debounce_s, min_conf)
        if keywords.language != "en":
            raise ConfigError(
                f"pocketsphinx has only a US-English model, voice.language is "
                f"{keywords.language!r}; configure a Vosk model (voice.vosk_model)"
            )
        from pocketsphinx import Config, Decoder, get_model_path

        self.keyphrases = keyphrases(list(keywords.forms), thresholds)
        self._form = {k.token: k.form for k in self.keyphrases}
        dict_lines = dict.fromkeys(
            f"{w} {p}\n" for k in self.keyphrases
            for w, p in zip(k.token.split(), k.phones, strict=True))
        with tempfile.TemporaryDirectory(prefix="lfd-kws-") as d:
            dic, kws = Path(d) / "keywords.dict", Path(d) / "keywords.kws"
            dic.write_text("".join(dict_lines), encoding="utf-8")
            kws.write_text("".join(f"{k.token} /{k.threshold:g}/\n" for k in self.keyphrases),
                           encoding="utf-8")
            cfg = Config(
                hmm=str(Path(get_model_path()) / "en-us" / "en-us"),
                dict=str(dic),
                kws=str(kws),
                lm=None,
                loglevel="FATAL",
            )
            self._dec = Decoder(cfg)
        log.info(
            "pocketsphinx: keyword search for %s",
            ", ".join(f"{k.name} [{' '.join(k.phones)}] ({k.threshold:g})"
                      for k in self.keyphrases),
        )
        self._dec.start_utt()
        self._utt_start = 0  # stream sample where the current utterance began
        self._reported = 0  # detections of this utterance already turned into hits

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        self._dec.process_raw(pcm.tobytes(), False, False)
        return self._new_detections() if self._dec.hyp() is not None else []

    def _finish(self) -> list[RawHit]:
        self._dec.end_utt()
        hits = self._new_detections() if self._dec.hyp() is not None else []
        self._dec.start_utt()
        self._utt_start, self._reported = self.timeline.total, 0
        return hits

    def _new_detections(self) -> list[RawHit]:
        segs = list(self._dec.seg())
        out = []
        for s in segs[self._reported :]:
            form = self._form.get(" ".join(s.word.split()))
            if form is None:
                continue
            out.append(
                RawHit(
                    spoken=form,
                    start_sample=self._utt_start + s.start_frame * SAMPLES_PER_FRAME,
                    end_sample=self._utt_start + (s.end_frame + 1) * SAMPLES_PER_FRAME,
                    conf=float(s.prob),
                    source="kws " + " ".join(s.word.split()),
                )
            )
        self._reported = len(segs)
        return out
