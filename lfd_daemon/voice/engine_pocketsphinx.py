"""pocketsphinx keyword search (kws) with the wheel's US-English acoustic model.

A small dictionary holds only the keywords' words: their CMUdict pronunciations plus extra
variants from the config (`voice.pocketsphinx_pronunciations`: British "grasp", the reduced
first vowel of "release", and how this acoustic model hears some voices). kws builds each
keyphrase from its words' first pronunciation only, so every pronunciation of a single-word
form is a keyphrase of its own (dictionary word `grasp_2` for `grasp(2)`), with its own
threshold (`voice.pocketsphinx_thresholds`, keyed by `form` or `form(n)`; smaller = more
permissive, 0 = off).

Two gates follow the threshold, both measured to separate true keywords from look-alikes in
espeak-ng speech under noise: a detection shorter than `min_duration_s` (false ones squeeze
the keyphrase into few frames: "task" heard as British "grasp") or with a posterior below
`min_prob` is dropped before debouncing.

One utterance spans the whole stream: kws keeps appending detections, which are reported
once each, and its search state stays constant in size (measured: flat memory over 10 min).
Restarting the utterance after each detection, as pocketsphinx's examples do, cuts words in
progress and lost true keywords after false ones. Segment frames count from the utterance
start, which is added.
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from lfd_daemon.errors import ConfigError
from lfd_daemon.voice.calibrate import Det
from lfd_daemon.voice.keywords import KeywordSet
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

log = logging.getLogger(__name__)

DEFAULT_THRESHOLD = 1e-20  # for a pronunciation without a calibrated threshold
SAMPLES_PER_FRAME = 160  # pocketsphinx frate 100 at 16 kHz
_PHONES = "AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T TH UH"
PHONES = frozenset((_PHONES + " UW V W Y Z ZH").split(" "))  # en-us model's (CMUdict's) phones


@cache
def _cmudict() -> dict[str, tuple[str, ...]]:
    from pocketsphinx import get_model_path

    prons: dict[str, list[str]] = {}
    with open(Path(get_model_path()) / "en-us" / "cmudict-en-us.dict", encoding="utf-8") as f:
        for line in f:
            word, _, phones = line.strip().partition(" ")
            prons.setdefault(word.split("(")[0], []).append(phones.strip())
    return {w: tuple(p) for w, p in prons.items()}


def pronunciations(words: Iterable[str], extra: Mapping[str, Sequence[str]]
                   ) -> dict[str, tuple[str, ...]]:
    """Every pronunciation of each word; ConfigError naming the words the model can't say."""
    cmu = _cmudict()
    phones = PHONES
    out, missing = {}, []
    for w in sorted(set(words)):
        more = tuple(" ".join(p.upper().split()) for p in extra.get(w, ()))
        bad = [p for p in more if not p or set(p.split()) - phones]
        if bad:
            raise ConfigError(f"voice.pocketsphinx_pronunciations.{w}: {bad[0]!r} is not a "
                              f"sequence of the model's phones ({' '.join(sorted(phones))})")
        p = tuple(dict.fromkeys(cmu.get(w, ()) + more))
        if p:
            out[w] = p
        else:
            missing.append(w)
    if missing:
        raise ConfigError(
            f"pocketsphinx: no pronunciation for {', '.join(map(repr, missing))} in its "
            "US-English dictionary; add one in voice.pocketsphinx_pronunciations or choose "
            "other voice.keywords spoken forms"
        )
    return out


@dataclass(frozen=True)
class Keyphrase:
    """One kws entry: a spoken form in one pronunciation, with its threshold."""

    name: str  # the config key: "grasp", "grasp(2)", "let go"
    form: str
    token: str  # its dictionary word(s): "grasp", "grasp_2", "let go"
    phones: tuple[str, ...]  # one pronunciation per word of the token
    threshold: float  # 0: not searched


def keyphrases(forms: Sequence[str], thresholds: Mapping[str, float],
               extra: Mapping[str, Sequence[str]]) -> list[Keyphrase]:
    """Every pronunciation variant of each form; threshold from `form(n)`, `form` or default."""
    prons = pronunciations((w for f in forms for w in f.split()), extra)
    names = set(forms) | {f"{f}({i + 1})" for f in forms if " " not in f
                          for i in range(len(prons[f]))}
    unknown = set(thresholds) - names
    if unknown:
        raise ConfigError(f"voice.pocketsphinx_thresholds: {', '.join(sorted(unknown))} "
                          f"match no spoken form or pronunciation (valid: "
                          f"{', '.join(sorted(names))})")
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


@dataclass(frozen=True)
class Detection:
    """One raw kws detection (before the gates): token searched at `threshold`."""

    token: str
    threshold: float
    start_sample: int  # from the utterance start
    end_sample: int
    prob: float

    @property
    def duration_s(self) -> float:
        return (self.end_sample - self.start_sample) / 16000.0


class KwsDecoder:
    """pocketsphinx in keyword-search mode over (token, phones, threshold) entries.

    One token may be searched at several thresholds (calibration): each copy is a
    dictionary word of its own, `token@k`.
    """

    def __init__(self, entries: Sequence[tuple[str, tuple[str, ...], float]]) -> None:
        from pocketsphinx import Config, Decoder, get_model_path

        self._entries = [(tok, thr) for tok, _, thr in entries]
        dict_lines, kws_lines = [], []
        for k, (tok, phones, thr) in enumerate(entries):
            words = [f"{w}@{k}" for w in tok.split()]
            dict_lines += [f"{w} {p}\n" for w, p in zip(words, phones, strict=True)]
            kws_lines.append(f"{' '.join(words)} /{thr:g}/\n")
        with tempfile.TemporaryDirectory(prefix="lfd-kws-") as d:
            dic, kws = Path(d) / "keywords.dict", Path(d) / "keywords.kws"
            dic.write_text("".join(dict_lines), encoding="utf-8")
            kws.write_text("".join(kws_lines), encoding="utf-8")
            self._dec = Decoder(Config(hmm=str(Path(get_model_path()) / "en-us" / "en-us"),
                                       dict=str(dic), kws=str(kws), lm=None, loglevel="FATAL"))
        self._dec.start_utt()
        self._reported = 0

    def process(self, pcm: np.ndarray) -> list[Detection]:
        self._dec.process_raw(pcm.tobytes(), False, False)
        return self._new() if self._dec.hyp() is not None else []

    def restart(self) -> list[Detection]:
        """End the utterance (its last detections) and start a new one."""
        self._dec.end_utt()
        out = self._new() if self._dec.hyp() is not None else []
        self._dec.start_utt()
        self._reported = 0
        return out

    def _new(self) -> list[Detection]:
        segs = list(self._dec.seg())
        out = []
        for s in segs[self._reported :]:
            tok, thr = self._entries[int(s.word.split()[0].rsplit("@", 1)[1])]
            out.append(Detection(tok, thr, s.start_frame * SAMPLES_PER_FRAME,
                                 (s.end_frame + 1) * SAMPLES_PER_FRAME, float(s.prob)))
        self._reported = len(segs)
        return out


def sweep(pcm: np.ndarray, phrases: Sequence[Keyphrase], thresholds: Sequence[float],
          chunk: int = 1600) -> list[Detection]:
    """Every detection of every keyphrase at every threshold (for calibration)."""
    dec = KwsDecoder([(k.token, k.phones, t) for k in phrases for t in thresholds])
    out = []
    for i in range(0, len(pcm), chunk):
        out += dec.process(pcm[i : i + chunk])
    return out + dec.restart()


class PocketsphinxSpotter(KeywordSpotter):
    engine = "pocketsphinx"

    def __init__(
        self,
        keywords: KeywordSet,
        thresholds: Mapping[str, float],
        debounce_s: float,
        min_conf: float,
        pronunciations: Mapping[str, Sequence[str]] | None = None,
        min_duration_s: float = 0.0,
        min_prob: float = 0.0,
    ) -> None:
        super().__init__(keywords, debounce_s, min_conf)
        if keywords.language != "en":
            raise ConfigError(
                f"pocketsphinx has only a US-English model, voice.language is "
                f"{keywords.language!r}; configure a Vosk model (voice.vosk_model)"
            )
        phrases = keyphrases(list(keywords.forms), thresholds, pronunciations or {})
        self.keyphrases = [k for k in phrases if k.threshold > 0]
        if not self.keyphrases:
            raise ConfigError("voice.pocketsphinx_thresholds: every pronunciation is off (0)")
        self._form = {k.token: k.form for k in self.keyphrases}
        self.min_duration_s, self.min_prob = min_duration_s, min_prob
        self._dec = KwsDecoder([(k.token, k.phones, k.threshold) for k in self.keyphrases])
        log.info(
            "pocketsphinx: keyword search for %s; gates: duration ≥ %.2f s, posterior ≥ %.2f",
            ", ".join(f"{k.name} [{' '.join(k.phones)}] ({k.threshold:g})"
                      for k in self.keyphrases), min_duration_s, min_prob,
        )
        self._utt_start = 0  # stream sample where the current utterance began

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        return self._hits(self._dec.process(pcm))

    def _finish(self) -> list[RawHit]:
        hits = self._hits(self._dec.restart())
        self._utt_start = self.timeline.total
        return hits

    def _hits(self, dets: list[Detection]) -> list[RawHit]:
        out = []
        for d in dets:
            start = self._utt_start + d.start_sample
            if d.duration_s < self.min_duration_s or d.prob < self.min_prob:
                log.debug("pocketsphinx: %s at %.2f s dropped: %.2f s long, posterior %.3f",
                          d.token, self.timeline.time_at(start), d.duration_s, d.prob)
                continue
            out.append(RawHit(self._form[d.token], start, self._utt_start + d.end_sample,
                              d.prob, f"kws {d.token}"))
        return out


def gated(dets: Sequence[Detection], phrases: Sequence[Keyphrase], min_duration_s: float,
          min_prob: float, offset_s: float = 0.0) -> tuple[Det, ...]:
    """Sweep detections that pass the gates, named by pronunciation, onsets in seconds."""
    name = {k.token: k.name for k in phrases}
    return tuple(Det(name[d.token], d.threshold, offset_s + d.start_sample / 16000.0,
                     d.duration_s, d.prob) for d in dets
                 if d.duration_s >= min_duration_s and d.prob >= min_prob)
