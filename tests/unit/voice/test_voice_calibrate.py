"""Threshold choice: pure, on hand-made detections."""

from __future__ import annotations

from lfd_daemon.voice.calibrate import Det, LabelledSet, choose_thresholds, outcome

EVENT_OF = {"grasp": "grasp", "grasp(2)": "grasp", "release": "release"}
THR = (1e-30, 1e-20, 1e-10)


def _dets(name: str, items: list[tuple[float, float]]) -> list[Det]:
    """(onset, weakest threshold at which it still fires) → detections at each threshold."""
    return [Det(name, thr, t, 0.4, 0.9) for t, weakest in items for thr in THR
            if thr <= weakest]


def _set() -> LabelledSet:
    truth = (("grasp", 1.0), ("grasp", 5.0), ("release", 9.0), ("grasp", 13.0))
    kw = (_dets("grasp", [(1.02, 1e-10), (5.05, 1e-30)])  # the second only when permissive
          + _dets("grasp(2)", [(13.1, 1e-20), (20.0, 1e-30)])  # 20.0: a look-alike
          + _dets("release", [(9.0, 1e-10), (9.5, 1e-30)]))  # 9.5: repeat, debounced
    neutral = _dets("grasp", [(3.0, 1e-30)]) + _dets("release", [(7.0, 1e-20)])
    return LabelledSet(truth, tuple(kw), tuple(neutral))


def test_thresholds_find_most_without_false_events() -> None:
    s = _set()
    rules = choose_thresholds([s], EVENT_OF, THR)
    # grasp at 1e-30 would find 5.0 but fire on neutral 3.0; grasp(2) at 1e-30 fires at 20.0
    assert rules == {"grasp": 1e-10, "grasp(2)": 1e-20, "release": 1e-10}
    o = outcome([s], rules, EVENT_OF, 0.25, 1.0)
    assert (o.found, o.total, o.false_keyword, o.false_neutral) == (3, 4, 0, 0)


def test_unneeded_pronunciations_are_switched_off() -> None:
    s = LabelledSet((("grasp", 1.0),), tuple(_dets("grasp", [(1.0, 1e-10)])
                                             + _dets("grasp(2)", [(1.0, 1e-10)])), ())
    rules = choose_thresholds([s], EVENT_OF, THR)
    assert sorted(rules.values()).count(0.0) == 2  # one grasp variant and release are off
    assert outcome([s], rules, EVENT_OF, 0.25, 1.0).found == 1


def test_onset_tolerance_and_event_kind() -> None:
    s = LabelledSet((("grasp", 1.0),), tuple(_dets("release", [(1.0, 1e-10)])
                                             + _dets("grasp", [(1.3, 1e-10)])), ())
    o = outcome([s], {"grasp": 1e-10, "release": 1e-10}, EVENT_OF, 0.25, 1.0)
    assert (o.found, o.false_keyword) == (0, 2)  # wrong event; 0.3 s late


def test_a_false_event_is_worth_false_cost_instances() -> None:
    """When every threshold gives a false event, finding enough instances still pays."""
    truth = tuple(("release", 10.0 * k) for k in range(8))
    kw = _dets("release", [(10.0 * k, 1e-10) for k in range(8)])
    s = LabelledSet(truth, tuple(kw), tuple(_dets("release", [(5.0, 1e-10)])))
    assert choose_thresholds([s], EVENT_OF, THR, false_cost=5.0)["release"] == 1e-10
    assert choose_thresholds([s], EVENT_OF, THR, false_cost=10.0)["release"] == 0.0
