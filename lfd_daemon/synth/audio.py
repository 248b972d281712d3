"""The soundtrack: keywords spoken at known onsets inside other speech, over room noise.

Every word is synthesized on its own (espeak-ng, one voice and rate per utterance), trimmed to
its speech by energy and placed at a chosen sample, so each word's onset is known exactly;
the keyword is framed by carrier words before and after it, and chatter fills the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.voice.dsp import FS_HZ, add_noise, speech_bounds

VOICES = ("en-us", "en-gb", "en-gb-x-rp", "en-us+f3", "en-gb-scotland", "en-us+m3")
_PRE = (("okay", "now", "I"), ("and", "now"), ("right", "I"), ("so", "I", "will"), ("now",))
_POST = {
    "grasp": (("the", "red", "cup"), ("it", "here"), ("the", "box"), ("this", "one")),
    "release": (("it", "there"), ("the", "cup", "now"), ("it",), ("it", "here")),
}
_CHATTER = (("let", "me", "show", "you"), ("this", "is", "easy"), ("over", "to", "the", "side"),
            ("moving", "it", "across"), ("almost", "there"), ("watch", "this"),
            ("one", "more", "time"))
_LEAD_GAP_S = (0.15, 0.25)  # silence before a keyword, so its onset shows in the energy
_WORD_GAP_S = (0.06, 0.12)
_MARGIN_S = 0.5  # chatter keeps this far from a keyword utterance


@dataclass(frozen=True)
class Word:
    word: str
    t_start: float  # run clock, s
    t_end: float
    voice: str
    keyword: bool


@dataclass(frozen=True, eq=False)
class Soundtrack:
    pcm: np.ndarray  # int16, 16 kHz mono; sample 0 is at t = offset_s
    offset_s: float
    words: tuple[Word, ...]


class _Voices:
    """espeak-ng pieces, trimmed to speech and cached: a word repeats across utterances."""

    def __init__(self) -> None:
        from lfd_daemon.voice.speech import synthesize

        self._synth = synthesize
        self._cache: dict[tuple[str, str, int], np.ndarray] = {}

    def __call__(self, word: str, voice: str, wpm: int) -> np.ndarray:
        key = (word, voice, wpm)
        if key not in self._cache:
            pcm = self._synth(word, voice, wpm)
            a, b = speech_bounds(pcm)
            self._cache[key] = pcm[a:b].astype(np.float64)
        return self._cache[key]


def _utterance(voices: _Voices, words: tuple[str, ...], voice: str, wpm: int,
               rng: np.random.Generator) -> tuple[list[np.ndarray], list[float]]:
    """The pieces of `words` and each one's start relative to the first (s)."""
    pieces = [voices(w, voice, wpm) for w in words]
    starts, t = [], 0.0
    for p in pieces:
        starts.append(t)
        t += len(p) / FS_HZ + float(rng.uniform(*_WORD_GAP_S))
    return pieces, starts


def make_soundtrack(
    keywords: list[tuple[str, float]],
    t_end_s: float,
    rng: np.random.Generator,
    *,
    snr_db: float = 20.0,
) -> Soundtrack:
    """Speech with each (word, onset) of `keywords` starting exactly at its onset (run clock).

    The audio starts a little before the first colour frame (a negative `offset_s`), as a
    microphone opened before the camera does.
    """
    voices = _Voices()
    offset = -float(rng.uniform(0.1, 0.3))
    n = int(np.ceil((t_end_s - offset) * FS_HZ))
    buf = np.zeros(n)
    words: list[Word] = []
    busy: list[tuple[float, float]] = []

    def put(piece: np.ndarray, t0: float, gain: float) -> tuple[float, float]:
        i = int(round((t0 - offset) * FS_HZ))
        j = min(n, i + len(piece))
        if i < 0 or i >= n:
            return t0, t0
        buf[i:j] += gain * piece[: j - i]
        return offset + i / FS_HZ, offset + j / FS_HZ

    for word, onset in keywords:
        voice = VOICES[int(rng.integers(len(VOICES)))]
        wpm = int(rng.integers(30, 38)) * 5
        gain = float(rng.uniform(0.6, 1.0))
        pre = _PRE[int(rng.integers(len(_PRE)))]
        post_set = _POST.get(word, _POST["release"])
        post = post_set[int(rng.integers(len(post_set)))]
        kw = voices(word, voice, wpm)
        a, b = put(kw, onset, gain)
        words.append(Word(word, a, b, voice, True))
        pieces, rel = _utterance(voices, pre, voice, wpm, rng)
        length = rel[-1] + len(pieces[-1]) / FS_HZ
        t0 = onset - float(rng.uniform(*_LEAD_GAP_S)) - length
        for w, p, r in zip(pre, pieces, rel, strict=True):
            words.append(Word(w, *put(p, t0 + r, gain), voice, False))
        pieces, rel = _utterance(voices, post, voice, wpm, rng)
        t1 = b + float(rng.uniform(0.1, 0.2))
        for w, p, r in zip(post, pieces, rel, strict=True):
            words.append(Word(w, *put(p, t1 + r, gain), voice, False))
        busy.append((t0 - _MARGIN_S, t1 + rel[-1] + len(pieces[-1]) / FS_HZ + _MARGIN_S))

    t = offset + 0.2
    while t < t_end_s - 1.0:
        chat = _CHATTER[int(rng.integers(len(_CHATTER)))]
        voice = VOICES[int(rng.integers(len(VOICES)))]
        wpm = int(rng.integers(30, 38)) * 5
        pieces, rel = _utterance(voices, chat, voice, wpm, rng)
        length = rel[-1] + len(pieces[-1]) / FS_HZ
        start = t + float(rng.uniform(0.2, 1.5))
        end = start + length
        clash = [b for a, b in busy if a < end and start < b]
        if clash:
            t = max(clash)
            continue
        if end > t_end_s - 0.1:
            break
        gain = float(rng.uniform(0.4, 0.8))
        for w, p, r in zip(chat, pieces, rel, strict=True):
            words.append(Word(w, *put(p, start + r, gain), voice, False))
        busy.append((start, end))
        t = end + 1.0

    peak = float(np.max(np.abs(buf))) if buf.size else 0.0
    pcm = np.round(buf * (0.6 * 32767 / peak if peak > 0 else 1.0)).astype(np.int16)
    pcm = add_noise(pcm, snr_db, rng)
    words.sort(key=lambda w: w.t_start)
    return Soundtrack(pcm, offset, tuple(words))
