"""The `transcript` engine: timestamped words from a file, as in the source paper.

`.csv` with header `t,word` (optional `t_end`, `conf`), or `.jsonl` with `{"t":..,"word":..}`
per line; times are already on the run clock. A word is an event name or one of its spoken
forms; other words are skipped. Events go through the same debouncer as the audio engines.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from lfd_daemon.errors import InputError
from lfd_daemon.messages import VoiceEvent
from lfd_daemon.voice.debounce import Debouncer, Hit
from lfd_daemon.voice.keywords import KeywordSet

log = logging.getLogger(__name__)
TRANSCRIPT_SUFFIXES = (".csv", ".jsonl")


@dataclass(frozen=True)
class Word:
    t: float
    word: str
    t_end: float
    conf: float


def read_transcript(path: str | Path) -> list[Word]:
    """Every row of a transcript, sorted by time; InputError naming the file and line."""
    path = Path(path)
    if path.suffix.lower() not in TRANSCRIPT_SUFFIXES:
        raise InputError(f"{path}: a transcript must be .csv (t,word) or .jsonl")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"transcript not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read transcript {path}: {e}") from None
    rows = _csv_rows(path, text) if path.suffix.lower() == ".csv" else _jsonl_rows(path, text)
    words = []
    for line, row in rows:
        try:
            t = float(row["t"])
            t_end = float(row.get("t_end") or t)
            conf = float(row.get("conf") or 1.0)
            word = row["word"]
            word = word.strip() if isinstance(word, str) else ""
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{path}:{line}: needs a number t and a word ({e})") from None
        if not (math.isfinite(t) and math.isfinite(t_end)) or t_end < t or not word:
            raise InputError(f"{path}:{line}: bad row t={t} t_end={t_end} word={word!r}")
        words.append(Word(t, word, t_end, conf))
    return sorted(words, key=lambda w: w.t)


def _csv_rows(path: Path, text: str) -> list[tuple[int, dict]]:
    reader = csv.DictReader(text.splitlines())
    fields = [f.strip() for f in reader.fieldnames or []]
    if "t" not in fields or "word" not in fields:
        raise InputError(f"{path}: CSV header must have t and word, got {','.join(fields)}")
    reader.fieldnames = fields
    return [(i + 2, row) for i, row in enumerate(reader)]


def _jsonl_rows(path: Path, text: str) -> list[tuple[int, dict]]:
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise InputError(f"{path}:{i}: not JSON: {e.msg}") from None
        if not isinstance(obj, dict):
            raise InputError(f"{path}:{i}: expected an object with t and word")
        rows.append((i, obj))
    return rows


def transcript_events(path: str | Path, keywords: KeywordSet, debounce_s: float,
                      min_conf: float) -> Iterator[VoiceEvent]:
    """The transcript's keyword events in time order, debounced like any engine's."""
    deb = Debouncer("transcript", debounce_s, min_conf)
    for w in read_transcript(path):
        event = keywords.event_for(w.word)
        if event is None:
            log.debug("transcript: %r at %.2f s is not a keyword", w.word, w.t)
            continue
        d = deb.push(Hit(event, w.word, w.t, w.t_end, w.conf))
        if d.event is None:
            log.info("transcript: %r at %.2f s dropped: %s", w.word, w.t, d.reason)
        else:
            yield d.event
