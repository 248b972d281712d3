"""Grid scoring: a word repeated within the shipped debounce is one expected event."""

from __future__ import annotations

from lfd_daemon.voice.corpus import Instance, score
from lfd_daemon.voice.grid import REPEAT_S, expected


def _i(event: str, t: float) -> Instance:
    return Instance(event, event, t, t + 0.4, "en-us", 150)


def test_a_repeat_within_the_debounce_is_one_expected_event() -> None:
    truth = [_i("grasp", 10.0), _i("grasp", 10.6), _i("release", 10.8), _i("grasp", 11.2),
             _i("grasp", 11.5), _i("grasp", 13.0)]
    assert REPEAT_S == 1.0
    # measured from the first of a run, as the debounce measures from the emitted event
    assert [(i.event, i.onset_s) for i in expected(truth)] == [
        ("grasp", 10.0), ("release", 10.8), ("grasp", 11.2), ("grasp", 13.0)]
    # one event at the first onset finds the command; one only at the repeat does not
    missed, false, _ = score([("grasp", 10.05)], expected(truth)[:1], 0.3)
    assert not missed and not false
    missed, false, _ = score([("grasp", 10.6)], expected(truth)[:1], 0.3)
    assert len(missed) == 1 and len(false) == 1
