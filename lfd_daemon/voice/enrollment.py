"""Per-user enrollment: takes of each keyword → templates and thresholds (pure but for files).

A take is checked (not silent, not clipped, long enough), trimmed to its speech and kept as
log-mel frames; distances between takes are taken on `features.features`, as the spotter
compares them. A keyword's threshold is `THRESHOLD_FACTOR` × its takes' largest
leave-one-out distance (how far the takes are from each other, by the spotter's own
subsequence DTW); the factor was chosen on the tuning part of the grid (DECISIONS.md). Two
keywords whose takes come closer than either's threshold would fire for each other: that is
refused, naming both and their distance.

The file is JSON, versioned, written atomically; it holds the frames, not audio.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.voice.dsp import FS_HZ, speech_bounds
from lfd_daemon.voice.dtw import best_scores
from lfd_daemon.voice.features import FLOOR, PARAMS, features, mel

FORMAT = "lfd-daemon enrollment"
VERSION = 1
MIN_TAKES, MAX_TAKES = 3, 5
MIN_SPEECH_S = 0.15
SILENT_PEAK = 0.01 * 32768  # below -40 dBFS: nothing was said
CLIPPED_FRAC = 0.001  # more samples at full scale than this: too loud
THRESHOLD_FACTOR = 0.9  # × the largest leave-one-out distance, chosen on the tuning part


@dataclass(frozen=True, eq=False)
class Enrollment:
    """What the template spotter needs: per spoken form its event, takes and threshold."""

    language: str
    forms: Mapping[str, str]  # spoken form → event
    templates: tuple[tuple[str, np.ndarray], ...]  # (form, mel band energies) per take
    thresholds: Mapping[str, float]  # per form, in normalised DTW distance


def trim_take(pcm: np.ndarray, label: str) -> np.ndarray:
    """The speech of one take, or InputError saying what is wrong with it."""
    x = np.asarray(pcm)
    peak = float(np.max(np.abs(x.astype(np.int32)))) if x.size else 0.0
    if peak < SILENT_PEAK:
        raise InputError(f"{label}: silent (peak {20 * np.log10(max(peak, 1) / 32768):.0f} "
                         "dBFS); speak closer to the microphone or raise its gain")
    if np.mean(np.abs(x.astype(np.int32)) >= 32767) > CLIPPED_FRAC:
        raise InputError(f"{label}: clipped (too loud); lower the microphone gain")
    a, b = speech_bounds(x, rel_db=-30.0)
    if (b - a) / FS_HZ < MIN_SPEECH_S:
        raise InputError(f"{label}: too short ({(b - a) / FS_HZ:.2f} s of speech, at least "
                         f"{MIN_SPEECH_S} s)")
    return x[a:b]


def enroll(takes: Mapping[str, Sequence[tuple[str, np.ndarray]]], forms: Mapping[str, str],
           language: str) -> Enrollment:
    """(label, pcm) takes per spoken form → an Enrollment; InputError for bad takes."""
    missing = [f for f in forms if f not in takes]
    if missing:
        raise InputError(f"no takes for {', '.join(map(repr, missing))}")
    mels: dict[str, list[np.ndarray]] = {}
    for form, tk in takes.items():
        if form not in forms:
            raise InputError(f"takes for {form!r}, which is not a keyword of language "
                             f"{language!r} ({', '.join(forms)})")
        if not MIN_TAKES <= len(tk) <= MAX_TAKES:
            raise InputError(f"{form!r}: {len(tk)} takes, need {MIN_TAKES}-{MAX_TAKES}")
        mels[form] = [mel(trim_take(pcm, label)) for label, pcm in tk]
    frames = {f: [features(m) for m in ms] for f, ms in mels.items()}
    thresholds = {f: THRESHOLD_FACTOR * max(_loo(fr)) for f, fr in frames.items()}
    for f, g in ((f, g) for f in frames for g in frames if f < g):
        d = min(min(best_scores(frames[f], t).min() for t in frames[g]),
                min(best_scores(frames[g], t).min() for t in frames[f]))
        if d <= max(thresholds[f], thresholds[g]):
            raise InputError(f"the takes of {f!r} and {g!r} are too similar (distance "
                             f"{d:.2f}, thresholds {thresholds[f]:.2f}/{thresholds[g]:.2f}); "
                             "choose keywords that sound more different")
    templates = tuple((f, m) for f in mels for m in mels[f])
    return Enrollment(language, dict(forms), templates, thresholds)


def _loo(takes: Sequence[np.ndarray]) -> list[float]:
    """Per take, the distance of the nearest other take matched inside it."""
    return [float(best_scores([t for j, t in enumerate(takes) if j != i], takes[i]).min())
            for i in range(len(takes))]


def save(path: Path, e: Enrollment) -> None:
    atomic_write_json(Path(path), {
        "format": FORMAT, "version": VERSION, "features": PARAMS, "language": e.language,
        "keywords": [{"form": f, "event": e.forms[f], "threshold": e.thresholds[f],
                      "takes": [np.round(np.log(t + FLOOR), 3).tolist()
                                for g, t in e.templates if g == f]}
                     for f in e.forms]})


def load(path: str | Path) -> Enrollment:
    """An enrollment file; InputError saying what is wrong with it."""
    p = Path(path).expanduser()
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"enrollment file not found: {p}") from None
    except (OSError, ValueError) as e:
        raise InputError(f"{p} is not a readable enrollment file: {e}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"{p} is not an lfd-daemon enrollment file")
    if data.get("version") != VERSION:
        raise InputError(f"{p}: enrollment version {data.get('version')!r}, this lfd-daemon "
                         f"reads version {VERSION}; enroll again")
    if data.get("features") != PARAMS:
        raise InputError(f"{p}: made with other features ({data.get('features')}); enroll again")
    try:
        forms, thr, templates = {}, {}, []
        for k in data["keywords"]:
            forms[str(k["form"])], thr[str(k["form"])] = str(k["event"]), float(k["threshold"])
            for t in k["takes"]:
                a = np.asarray(t, np.float64)
                if a.ndim != 2 or a.shape[1] != PARAMS["n_mels"] or len(a) < 3:
                    raise ValueError(f"a take of {k['form']!r} has shape {a.shape}")
                templates.append((str(k["form"]), np.maximum(np.exp(a) - FLOOR, 0.0)))
        language = str(data["language"])
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{p}: malformed enrollment ({e})") from None
    if not templates:
        raise InputError(f"{p}: no takes")
    return Enrollment(language, forms, tuple(templates), thr)
