"""Vosk keyword spotting: a recogniser restricted by a grammar to the keywords' spoken forms.

The grammar holds the spoken forms plus `[unk]`, which absorbs every other word; a model
without `[unk]` in its vocabulary gets filler words instead (config `voice.vosk_fillers`),
with a warning, since otherwise any sound is forced into a keyword. Final results carry the
word timestamps; they arrive only after an endpoint (about 1 s of silence). For latency, a
partial result that holds a keyword unchanged for `partial_hold_s` ends the utterance at
once, which turns it into a final result with timestamps. Word times count from the
recogniser's start across utterances, i.e. in stream samples.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from lfd_daemon.errors import ConfigError
from lfd_daemon.voice.dsp import FS_HZ
from lfd_daemon.voice.keywords import KeywordSet, normalize
from lfd_daemon.voice.spotter import KeywordSpotter, RawHit

log = logging.getLogger(__name__)
UNK = "[unk]"
HOW_TO_GET = ("get one with `lfd-daemon models fetch vosk-en-small` and set voice.vosk_model "
              "or $LFD_VOSK_MODEL to the printed path")
_REQUIRED = ("am/final.mdl", "conf/model.conf")


def load_model(path: str | Path) -> object:
    """A `vosk.Model`; ConfigError naming the path and how to get a model if it can't load."""
    import vosk

    p = Path(path).expanduser()
    if not str(path):
        raise ConfigError(f"no Vosk model configured; {HOW_TO_GET}")
    if not p.is_dir():
        raise ConfigError(f"Vosk model directory {p} does not exist; {HOW_TO_GET}")
    missing = [f for f in _REQUIRED if not (p / f).is_file()]
    if missing:
        raise ConfigError(f"{p} is not a Vosk model (no {', '.join(missing)}); {HOW_TO_GET}")
    vosk.SetLogLevel(-1)
    with _stderr_to_text() as kaldi:  # Kaldi prints its ERROR lines whatever the log level
        try:
            model = vosk.Model(str(p))
        except Exception:  # vosk raises a bare Exception when Kaldi refuses the files
            model = None
    if model is None:
        why = " ".join(kaldi.text.split()) or "unknown reason"
        raise ConfigError(f"Vosk cannot load the model in {p} ({why}); {HOW_TO_GET}")
    log.info("vosk: model %s loaded", p)
    return model


class _Captured:
    text = ""


@contextmanager
def _stderr_to_text() -> Iterator[_Captured]:
    """Collect what native code writes to fd 2 (one line per error, not Kaldi's noise)."""
    out = _Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines = tmp.read().decode(errors="replace").splitlines()
            out.text = "; ".join(ln.split(") ", 1)[-1] for ln in lines if "ERROR" in ln)


def in_vocabulary(model: object, form: str) -> bool:
    return all(model.vosk_model_find_word(w) >= 0 for w in form.split())  # type: ignore[attr-defined]


def grammar(model: object, keywords: KeywordSet, fillers: Sequence[str], path: str
            ) -> tuple[KeywordSet, list[str]]:
    """The vocabulary check: the forms the model knows, and the grammar's phrase list."""
    known = [f for f in keywords.forms if in_vocabulary(model, f)]
    unknown = [f for f in keywords.forms if f not in known]
    if not known:
        raise ConfigError(
            f"none of the keyword forms {', '.join(map(repr, keywords.forms))} is in the "
            f"vocabulary of the Vosk model {path} (language {keywords.language!r}); use a "
            f"model of that language or change voice.keywords; {HOW_TO_GET}")
    if unknown:
        log.warning("vosk: %s not in the vocabulary of %s, not spotted",
                    ", ".join(map(repr, unknown)), path)
    phrases = list(known)
    if in_vocabulary(model, UNK):
        phrases.append(UNK)
    else:
        fill = [normalize(f) for f in fillers
                if in_vocabulary(model, normalize(f)) and normalize(f) not in keywords.forms]
        log.warning("vosk: model %s has no %s; grammar gets filler words instead: %s", path,
                    UNK, ", ".join(fill) or "none (every sound will be heard as a keyword)")
        phrases += fill
    return keywords.restricted(known), phrases


class VoskSpotter(KeywordSpotter):
    engine = "vosk"

    def __init__(self, keywords: KeywordSet, model_path: str | Path, fillers: Sequence[str],
                 partial_hold_s: float, debounce_s: float, min_conf: float,
                 model: object | None = None) -> None:
        import vosk

        model = model if model is not None else load_model(model_path)
        kws, phrases = grammar(model, keywords, fillers, str(model_path))
        super().__init__(kws, debounce_s, min_conf)
        self.phrases = phrases
        self._rec = vosk.KaldiRecognizer(model, FS_HZ, json.dumps(phrases, ensure_ascii=False))
        self._rec.SetWords(True)
        self.partial_hold = int(round(partial_hold_s * FS_HZ))
        self._partial = ""
        self._partial_since = 0
        log.info("vosk: grammar %s", phrases)

    def _accept(self, pcm: np.ndarray) -> list[RawHit]:
        end = self.timeline.total  # stream sample after this chunk
        if self._rec.AcceptWaveform(pcm.tobytes()):
            self._partial = ""
            return self._hits(self._rec.Result(), "final")
        text = normalize(json.loads(self._rec.PartialResult()).get("partial", ""))
        if text != self._partial:
            self._partial, self._partial_since = text, end
        if text and self.keywords.find(text.split()) and end - self._partial_since >= (
                self.partial_hold):
            self._partial = ""
            return self._hits(self._rec.FinalResult(), "partial")
        return []

    def _finish(self) -> list[RawHit]:
        self._partial = ""
        return self._hits(self._rec.FinalResult(), "end")

    def _hits(self, result: str, source: str) -> list[RawHit]:
        words = json.loads(result).get("result", [])
        toks = [normalize(w["word"]) for w in words]
        if toks:
            log.debug("vosk: heard %s (%s)", " ".join(toks), source)
        out = []
        for a, b, form in self.keywords.find(toks):
            ws = words[a:b]
            out.append(RawHit(form, ws[0]["start"] * FS_HZ, ws[-1]["end"] * FS_HZ,
                              float(min(w.get("conf", 1.0) for w in ws)), source))
        return out
