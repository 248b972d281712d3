"""The transcript engine: .csv (t,word) and .jsonl files, keyword mapping, debounce."""

from __future__ import annotations

import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.voice.engine_transcript import read_transcript, transcript_events
from lfd_daemon.voice.keywords import KeywordSet

KS = KeywordSet.from_map({"en": {"grasp": ["grasp", "grab"], "release": ["let go"]}}, "en")


def test_csv_words_become_events(tmp_path) -> None:
    p = tmp_path / "t.csv"
    p.write_text("t,word\n3.5,release\n1.25,Grab\n1.7,grasp\n2.0,hello\n5.0,let go\n")
    ev = list(transcript_events(p, KS, debounce_s=1.0, min_conf=0.0))
    assert [(e.word, e.t, e.spoken, e.engine) for e in ev] == [
        ("grasp", 1.25, "Grab", "transcript"), ("release", 3.5, "release", "transcript"),
        ("release", 5.0, "let go", "transcript")]
    # "grasp" at 1.7 is a repeat within 1 s; "let go" at 5.0 is 1.5 s after "release"
    ev = list(transcript_events(p, KS, debounce_s=0.2, min_conf=0.0))
    assert [e.t for e in ev] == [1.25, 1.7, 3.5, 5.0]


def test_jsonl_with_end_and_confidence(tmp_path) -> None:
    p = tmp_path / "t.jsonl"
    p.write_text('{"t": 0.5, "word": "grasp", "t_end": 0.9}\n\n'
                 '{"t": 2.0, "word": "let go", "conf": 0.2}\n')
    ev = list(transcript_events(p, KS, 1.0, min_conf=0.5))
    assert [(e.word, e.t_start, e.t_end) for e in ev] == [("grasp", 0.5, 0.9)]


@pytest.mark.parametrize("name, text, msg", [
    ("a.csv", "time,word\n1,grasp\n", "header must have t and word"),
    ("a.csv", "t,word\n1,grasp\nx,release\n", "a.csv:3"),
    ("a.csv", "t,word\nnan,grasp\n", "bad row"),
    ("a.jsonl", '{"t": 1, "word": "grasp"}\n{oops\n', "a.jsonl:2: not JSON"),
    ("a.jsonl", '[1, "grasp"]\n', "expected an object"),
    ("a.txt", "1 grasp\n", "must be .csv"),
])
def test_bad_transcripts(tmp_path, name, text, msg) -> None:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputError, match=msg):
        read_transcript(p)


def test_missing_file(tmp_path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_transcript(tmp_path / "none.csv")
