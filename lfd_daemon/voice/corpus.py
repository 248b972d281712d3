"""Seeded synthetic speech with keywords at known onsets (espeak-ng), for tests and benchmarks.

Each keyword instance is a sentence "<before> <keyword> <after>" in a random voice and speed;
sentences are joined by pauses and pink noise is added at a random SNR. Onsets are known by
construction (`speech.splice`). The evaluation grid (`grid.py`) is what measures engines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from lfd_daemon.voice.dsp import FS_HZ, noise_sigma, with_noise
from lfd_daemon.voice.speech import splice, synthesize

# espeak-ng voices: US, British (RP, Scottish), Caribbean; male and female variants.
VOICES = (
    "en-us",
    "en-gb",
    "en-us+m3",
    "en-us+f3",
    "en-gb+f2",
    "en-gb+m4",
    "en-gb-scotland",
    "en-029+m1",
    "en-gb-x-rp+f4",
    "en-us+m7",
)
BEFORE = (
    "now I will",
    "okay",
    "and then I",
    "please",
    "I am going to",
    "time to",
    "watch me",
    "next I",
    "right, now",
    "so I",
)
AFTER = (
    "the red cup",
    "it now",
    "the small box",
    "the bottle here",
    "this block",
    "it carefully",
    "the object",
    "the tool on the table",
    "it",
    "the handle",
)
# Words that sound like the keywords (issue 4 asks which were tried and what happened).
CONFUSABLE = (
    "the grass is green",
    "what a relief",
    "we signed a lease",
    "a crab on the sand",
    "let's go home",
    "he was released",
    "the glass is full",
    "please sit down",
    "a grassy hill",
    "relieve the pain",
    "the police arrived",
    "a long lease on the flat",
)


@dataclass(frozen=True)
class Instance:
    """One spoken keyword in a corpus, where its speech starts and ends."""

    event: str
    spoken: str
    onset_s: float
    end_s: float
    voice: str
    speed_wpm: int


@dataclass(frozen=True, eq=False)
class Corpus:
    pcm: np.ndarray  # int16 16 kHz
    instances: tuple[Instance, ...]
    sentences: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        return len(self.pcm) / FS_HZ


@lru_cache(maxsize=4096)
def _synth(text: str, voice: str, speed: int) -> np.ndarray:
    a = synthesize(text, voice, speed)
    a.setflags(write=False)
    return a


def keyword_corpus(
    seed: int,
    n_instances: int,
    forms: Mapping[str, str],
    snr_db: tuple[float, float] = (10.0, 20.0),
    voices: Sequence[str] = VOICES,
    speeds_wpm: tuple[int, int] = (130, 200),
) -> Corpus:
    """`n_instances` keyword sentences, cycling through the spoken forms (form → event)."""
    rng = np.random.default_rng(seed)
    spoken = sorted(forms)
    plan = []
    for i in range(n_instances):
        form = spoken[i % len(spoken)]
        parts = [str(rng.choice(BEFORE)), form, str(rng.choice(AFTER))]
        if rng.random() < 0.2:  # sometimes the keyword alone, at a sentence edge
            parts = [form, parts[2]] if rng.random() < 0.5 else [parts[0], form]
        plan.append(_Sentence(rng, parts, parts.index(form), voices, speeds_wpm, snr_db))
    pcm, spans = _assemble(rng, plan)
    instances = tuple(
        Instance(forms[s.parts[s.key]], s.parts[s.key], a, b, s.voice, s.speed)
        for s, (a, b) in zip(plan, spans, strict=True)
    )
    return Corpus(pcm, instances, tuple(" ".join(s.parts) for s in plan))


class _Sentence:
    """Parts spoken in one voice, speed and noise level, then a pause."""

    def __init__(
        self,
        rng: np.random.Generator,
        parts: list[str],
        key: int,
        voices: Sequence[str],
        speeds_wpm: tuple[int, int],
        snr_db: tuple[float, float],
    ) -> None:
        self.parts, self.key = parts, key
        self.voice = str(rng.choice(voices))
        self.speed = int(rng.integers(speeds_wpm[0], speeds_wpm[1] + 1))
        self.snr_db = float(rng.uniform(*snr_db))
        gaps = [float(rng.uniform(0.02, 0.12)) for _ in parts[1:]]
        self.audio = splice([_synth(p, self.voice, self.speed) for p in parts], gaps)
        self.pause_s = float(rng.uniform(0.6, 1.6))

    @property
    def duration_s(self) -> float:
        return len(self.audio.pcm) / FS_HZ + self.pause_s


def _assemble(
    rng: np.random.Generator, plan: Sequence[_Sentence]
) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Sentences → noisy audio and each sentence's key part (start, end) in seconds.

    The noise level is set per sentence from its own speech power and SNR, so the corpus
    spans the SNR range; the lead-in silence gets the first sentence's noise.
    """
    lead = np.zeros(int(rng.uniform(0.3, 0.8) * FS_HZ), np.int16)
    segs, sigmas, spans = [lead], [noise_sigma(plan[0].audio.pcm, plan[0].snr_db)], []
    n = len(lead)
    for s in plan:
        seg = np.concatenate([s.audio.pcm, np.zeros(int(s.pause_s * FS_HZ), np.int16)])
        spans.append((n / FS_HZ + s.audio.starts_s[s.key], n / FS_HZ + s.audio.ends_s[s.key]))
        segs.append(seg)
        sigmas.append(noise_sigma(s.audio.pcm, s.snr_db))
        n += len(seg)
    noisy = [with_noise(seg, sigma, rng) for seg, sigma in zip(segs, sigmas, strict=True)]
    return np.concatenate(noisy), spans


def match(
    events: Sequence[tuple[str, float]], truth: Sequence[Instance], tol_s: float
) -> list[int | None]:
    """For each (event, onset) in turn, the index of the nearest truth instance of its word
    within `tol_s` not matched before; None for a false event."""
    used: set[int] = set()
    out: list[int | None] = []
    for ev, t in events:
        best = None
        for k, inst in enumerate(truth):
            if k in used or inst.event != ev or abs(t - inst.onset_s) > tol_s:
                continue
            if best is None or abs(t - inst.onset_s) < abs(t - truth[best].onset_s):
                best = k
        if best is not None:
            used.add(best)
        out.append(best)
    return out


def score(
    events: Sequence[tuple[str, float]], truth: Sequence[Instance], tol_s: float
) -> tuple[list[Instance], list[tuple[str, float]], list[float]]:
    """Match (event, onset) to truth within `tol_s`: (missed, false events, onset errors)."""
    ks = match(events, truth, tol_s)
    false = [e for e, k in zip(events, ks, strict=True) if k is None]
    errors = [t - truth[k].onset_s for (_, t), k in zip(events, ks, strict=True) if k is not None]
    used = set(ks)
    return [inst for k, inst in enumerate(truth) if k not in used], false, errors
