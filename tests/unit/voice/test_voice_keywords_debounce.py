"""Keyword sets and the debouncer: pure, no audio."""

from __future__ import annotations

import pytest

from lfd_daemon.voice.debounce import Debouncer, Hit
from lfd_daemon.voice.keywords import KeywordSet

KW = {"en": {"grasp": ["grasp", "Grab"], "release": ["release", "let  go"]}}


def test_forms_are_normalised_and_mapped() -> None:
    ks = KeywordSet.from_map(KW, "en")
    assert ks.forms == {"grasp": "grasp", "grab": "grasp", "release": "release",
                        "let go": "release"}
    assert ks.events == ("grasp", "release")
    assert ks.event_for("GRAB") == "grasp" and ks.event_for("release") == "release"
    assert ks.event_for("grass") is None


def test_find_prefers_multi_word_forms() -> None:
    ks = KeywordSet.from_map({"en": {"release": ["let go", "go"], "grasp": ["grab"]}}, "en")
    words = ["now", "let", "go", "of", "it", "and", "go", "grab"]
    assert ks.find(words) == [(1, 3, "let go"), (6, 7, "go"), (7, 8, "grab")]


@pytest.mark.parametrize("table, lang, msg", [
    (KW, "de", "no keywords for language 'de'"),
    ({"en": {"grasp": ["grab"], "release": ["grab"]}}, "en", "in both"),
    ({"en": {"grasp": [" "]}}, "en", "empty spoken form"),
    ({"en": {}}, "en", "no spoken forms"),
])
def test_bad_tables(table, lang, msg) -> None:
    with pytest.raises(ValueError, match=msg):
        KeywordSet.from_map(table, lang)


def _hit(event: str, t: float, dur: float = 0.4, conf: float = 1.0) -> Hit:
    return Hit(event, event, t, t + dur, conf)


def test_repeats_within_the_window_are_one_event() -> None:
    d = Debouncer("x", window_s=1.0, min_conf=0.5)
    first = d.push(_hit("grasp", 2.0))
    assert first.event is not None and first.event.t == first.event.t_start == 2.0
    assert d.push(_hit("grasp", 2.9)).event is None  # within 1 s of the onset
    assert d.push(_hit("release", 2.9)).event is not None  # other events are independent
    assert d.push(_hit("grasp", 3.1)).event is not None  # 1.1 s after the emitted one


def test_overlapping_hits_merge_even_past_the_window() -> None:
    d = Debouncer("x", window_s=0.2, min_conf=0.0)
    assert d.push(_hit("grasp", 1.0, dur=1.5)).event is not None
    r = d.push(_hit("grasp", 2.0))  # a partial result and the final of one long word
    assert r.event is None and "repeat" in r.reason


def test_low_confidence_is_dropped_with_a_reason() -> None:
    d = Debouncer("x", window_s=1.0, min_conf=0.5)
    r = d.push(_hit("grasp", 1.0, conf=0.3))
    assert r.event is None and r.low_conf and "0.30 < 0.50" in r.reason
    assert d.push(_hit("grasp", 1.1, conf=0.9)).event is not None  # not debounced by it
