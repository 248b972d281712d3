"""Choosing pocketsphinx thresholds on labelled speech (pure: detections in, thresholds out).

Every pronunciation is searched at several thresholds at once (`engine_pocketsphinx.sweep`).
Per event, a greedy search then adds (or loosens) the (pronunciation, threshold) that most
improves found − false_cost × false events, false events counted in the keyword speech and
in the neutral speech; ties go to the stricter threshold, which leaves more margin.
Pronunciations never chosen are switched off (threshold 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Det:
    """A detection of pronunciation `name` searched at `threshold`, after the gates."""

    name: str
    threshold: float
    t_start: float
    duration_s: float
    prob: float


@dataclass(frozen=True)
class LabelledSet:
    """Detections in keyword speech with its truth (event, onset), and in neutral speech."""

    truth: tuple[tuple[str, float], ...]
    keyword_dets: tuple[Det, ...]
    neutral_dets: tuple[Det, ...]


@dataclass(frozen=True)
class Outcome:
    found: int
    total: int
    false_keyword: int  # events in keyword speech matching no instance of their event
    false_neutral: int


def events(dets: Sequence[Det], rules: Mapping[str, float], event_of: Mapping[str, str],
           debounce_s: float) -> list[tuple[str, float]]:
    """(event, onset) that `rules` (name → threshold) give, debounced per event."""
    hits = sorted(((event_of[d.name], d.t_start) for d in dets
                   if rules.get(d.name) == d.threshold), key=lambda h: h[1])
    out: list[tuple[str, float]] = []
    last: dict[str, float] = {}
    for ev, t in hits:
        if ev in last and t - last[ev] < debounce_s:
            continue
        last[ev] = t
        out.append((ev, t))
    return out


def match(evs: Sequence[tuple[str, float]], truth: Sequence[tuple[str, float]], tol_s: float
          ) -> tuple[set[int], int]:
    """Indices of truth instances found within `tol_s` (each once), and the false events."""
    used: set[int] = set()
    false = 0
    for ev, t in evs:
        cands = [k for k, (e, t0) in enumerate(truth)
                 if k not in used and e == ev and abs(t - t0) <= tol_s]
        if cands:
            used.add(min(cands, key=lambda k: abs(t - truth[k][1])))
        else:
            false += 1
    return used, false


def outcome(sets: Sequence[LabelledSet], rules: Mapping[str, float],
            event_of: Mapping[str, str], tol_s: float, debounce_s: float,
            event: str | None = None) -> Outcome:
    """How `rules` do on `sets` (only `event`'s instances and events, if given)."""
    keep = {n: t for n, t in rules.items() if event is None or event_of[n] == event}
    found = total = fk = fn = 0
    for s in sets:
        truth = [x for x in s.truth if event is None or x[0] == event]
        used, false = match(events(s.keyword_dets, keep, event_of, debounce_s), truth, tol_s)
        found, total, fk = found + len(used), total + len(truth), fk + false
        fn += len(events(s.neutral_dets, keep, event_of, debounce_s))
    return Outcome(found, total, fk, fn)


def choose_thresholds(sets: Sequence[LabelledSet], event_of: Mapping[str, str],
                      thresholds: Sequence[float], tol_s: float = 0.25,
                      debounce_s: float = 1.0, false_cost: float = 5.0) -> dict[str, float]:
    """name → threshold (0 = off) maximising found − false_cost × false events on `sets`."""
    chosen: dict[str, float] = {}
    for event in dict.fromkeys(event_of.values()):
        names = [n for n, e in event_of.items() if e == event]
        rules: dict[str, float] = {}
        best_score = 0.0
        while True:
            best: tuple[tuple[float, float], str, float] | None = None
            for n in names:
                for thr in thresholds:
                    if rules.get(n) == thr:
                        continue
                    o = outcome(sets, {**rules, n: thr}, event_of, tol_s, debounce_s, event)
                    score = o.found - false_cost * (o.false_keyword + o.false_neutral)
                    if score <= best_score:
                        continue
                    key = (score, thr)
                    if best is None or key > best[0]:
                        best = (key, n, thr)
            if best is None:
                break
            (best_score, _), n, thr = best
            rules[n] = thr
        chosen.update({n: rules.get(n, 0.0) for n in names})
    return chosen
