"""Motion fusion's pure rules on a designed speed profile, the segments.json marks, and the
acknowledgement of accepted events (terminal line, Rerun text log)."""

from __future__ import annotations

import io

import numpy as np

from lfd_daemon.config import RerunConfig
from lfd_daemon.daemon.ack import Acknowledger, ack_line, earcon
from lfd_daemon.logging_rerun.logger import RunLogger, open_recording
from lfd_daemon.messages import Segment, VoiceEvent
from lfd_daemon.segmentation import fusion as fu
from lfd_daemon.segmentation.records import segment_record

DT = 1 / 30


def _bump(t: np.ndarray, t0: float, T: float, peak: float) -> np.ndarray:
    """Minimum-jerk speed over [t0, t0 + T] with the given peak."""
    u = np.clip((t - t0) / T, 0, 1)
    return peak * 16 * u**2 * (1 - u) ** 2


def _cycle() -> tuple[np.ndarray, np.ndarray]:
    """Rest, reach 0.5-1.7, still 1.7-2.4, move 2.4-3.8 and its approach 3.75-4.4, still
    4.4-5.2, retreat 5.2-6.3, rest."""
    t = np.arange(0, 7, DT)
    v = (_bump(t, 0.5, 1.2, 0.5) + _bump(t, 2.4, 1.4, 0.6) + _bump(t, 3.75, 0.65, 0.1)
         + _bump(t, 5.2, 1.1, 0.5))
    return t, v


def test_slowdowns_are_the_rests_not_the_dip_between_move_and_position():
    t, v = _cycle()
    spans = fu.slowdowns(t, v)
    starts = spans[:, 0]
    assert len(spans) == 4  # start rest, grasp, release, end rest: not the dip near 3.8 s
    assert 1.5 < starts[1] < 1.75 and 4.2 < starts[2] < 4.45
    assert np.all(spans[:, 2] >= spans[:, 0]) and np.all(spans[:, 3] <= spans[:, 1])


def test_missing_words_are_placed_at_the_rests():
    t, v = _cycle()
    spans = fu.slowdowns(t, v)
    g = fu.missing_grasp(spans, 5.0)  # the release heard at 5.0 s, its grasp not
    assert g is not None and 1.7 <= g <= 1.7 + fu.GRASP_AFTER_S + 0.1
    r = fu.missing_release(spans, 1.8, t[-1])  # the grasp heard, the release not
    assert r is not None and 5.2 - fu.RELEASE_BEFORE_S - 0.1 <= r <= 5.2
    assert fu.near_slowdown(2.0, spans) and not fu.near_slowdown(3.1, spans)
    assert fu.missing_grasp(spans[2:], 5.0) is None  # no slow-down before the release's own


def test_segment_record_marks_only_what_differs():
    assert segment_record(Segment("grasp", 1.0, 1.0, 0)) == {"label": "grasp", "t": 1.0,
                                                              "cycle": 0}
    assert segment_record(Segment("release", 2.0, 2.0, 1, source="motion"))["source"] == "motion"
    assert segment_record(Segment("grasp", 1.0, 1.0, 0, flagged=True))["flagged"] is True


def test_acknowledgement_line_and_earcon():
    out = io.StringIO()
    ack = Acknowledger("off", out)
    ack("grasp", 2.016, "voice")
    ack("release", 4.9, "motion")
    assert out.getvalue().splitlines() == [ack_line("grasp", 2.016, "voice"),
                                           "lfd-daemon: release at t=4.90 s (motion)"]
    tone = earcon("grasp")
    assert tone.dtype == np.float32 and 0.05 < len(tone) / 22050 < 0.2
    assert np.max(np.abs(tone)) <= 0.31 and abs(tone[0]) < 1e-3


def test_rerun_text_log_names_the_source(tmp_path):
    import rerun as rr

    rec = open_recording(tmp_path / "run.rrd")
    log = RunLogger(rec, RerunConfig())
    log.log_voice(VoiceEvent("grasp", 1.0, 1.3, 1.0, 0.9, "pocketsphinx"))
    log.log_segment(Segment("release", 3.0, 3.0, 0, source="motion"))
    rec.flush()
    df = rr.dataframe.load_recording(str(tmp_path / "run.rrd"))
    texts = df.view(index="log_time", contents="/voice/**").select().read_all().column(
        "/voice/words:Text").to_pylist()
    flat = [x for v in texts if v for x in (v if isinstance(v, list) else [v])]
    assert any(x.startswith("grasp (voice:") for x in flat), flat
    assert any(x.startswith("release (motion:") for x in flat), flat


def _segment(v: np.ndarray, t: np.ndarray, words: list[tuple[float, str]],
             aperture_m: np.ndarray | None = None) -> list:
    """The online segmenter with fusion over a hand moving along x at speed v, words heard;
    its thumb and index tips `aperture_m` apart (default: not known, all landmarks at 0)."""
    from lfd_daemon.config import SegmentationConfig
    from lfd_daemon.messages import HandState
    from lfd_daemon.segmentation.online import OnlineSegmenter

    seg = OnlineSegmenter(SegmentationConfig(), fusion=True)
    x = np.cumsum(v) * DT
    out = [seg.on_voice(VoiceEvent(w, tw, tw, tw, 1.0, "test")) for tw, w in words]
    for i, ti in enumerate(t):
        pos = np.array([x[i], 0.0, 1.0])
        lm = np.zeros((21, 3))
        if aperture_m is not None:
            lm[4, 0] = aperture_m[i]  # the thumb tip; the index tip (8) at 0
        out.append(seg.on_state(HandState(i, float(ti), True, pos, np.array([v[i], 0, 0]),
                                          lm, False)))
    out.append(seg.finish())
    return [o for batch in out for o in batch]


def test_a_release_far_from_motion_is_held_back_and_replaced_by_a_later_one():
    """A false release in the middle of the move (3.1 s) then the real one at the rest: one
    cycle, released at the rest; the false one is reported, not acted on."""
    t, v = _cycle()
    out = _segment(v, t, [(1.8, "grasp"), (3.1, "release"), (4.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert segs[-1].t_start == 4.6 and not segs[-1].flagged
    assert any(getattr(o, "kind", None) == "far_from_motion" and o.t == 3.1 for o in out)


def test_a_release_in_the_rest_of_its_grasp_is_held_back():
    """A false release while the hand still rests where it grasped (no move between): the
    cycle is not cut there; the real release at the place ends it."""
    t, v = _cycle()
    out = _segment(v, t, [(1.8, "grasp"), (2.25, "release"), (4.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert segs[-1].t_start == 4.6 and not segs[-1].flagged
    assert any(o.t == 2.25 and "before any move" in o.message for o in out
               if not isinstance(o, Segment))


def test_a_grasp_in_the_rest_where_the_reach_begins_is_not_acted_on():
    """Right after a release, at the same rest: no reach yet, so not the next grasp."""
    t, v = _two_cycles()
    out = _segment(v, t, [(1.8, "grasp"), (4.6, "release"), (5.0, "grasp"), (8.8, "grasp"),
                          (11.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    assert [s.t_start for s in segs if s.discrete] == [1.8, 4.6, 8.8, 11.6]


def test_a_far_grasp_in_the_reach_waits_and_a_later_one_replaces_it():
    """A false grasp while the hand is still on its way (far from any slow-down) is held
    back: the real one at the rest takes its place, and the reach is whole."""
    t, v = _cycle()
    out = _segment(v, t, [(1.0, "grasp"), (1.8, "grasp"), (4.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert segs[1].t_start == 1.8 and not segs[1].flagged
    assert "duplicate_grasp" not in _kinds(out) and "far_from_motion" in _kinds(out)


def test_a_grasp_while_the_hand_stays_open_is_not_acted_on():
    """A false grasp at the rest between cycles: the speed cannot tell it from the pick, the
    aperture can (the hand is open there and was closed when it last held)."""
    t, v = _two_cycles()
    words = [(1.8, "grasp"), (4.6, "release"), (7.1, "grasp"), (8.8, "grasp"),
             (11.6, "release")]
    out = _segment(v, t, words, _pinching(t))
    assert [s.t_start for s in out if isinstance(s, Segment) and s.discrete] == [
        1.8, 4.6, 8.8, 11.6]
    assert any(o.t == 7.1 and "stays open" in o.message for o in out
               if not isinstance(o, Segment))
    out = _segment(v, t, words)  # the aperture not known: taken, as the speed allows
    assert [s.t_start for s in out if isinstance(s, Segment) and s.discrete][2] == 7.1


def test_a_grasp_heard_after_the_hand_closed_and_set_off_is_placed_where_it_rested():
    """The first "grasp" missed and its repeat heard as the hand leaves with the object: the
    grasp goes back where the hand came to rest and closed, told; the speed alone keeps it."""
    t, v = _cycle()
    spans = fu.slowdowns(t, v)
    t_late = float(spans[1, 1]) + 0.2  # set off, still near that slow-down
    words = [(t_late, "grasp"), (4.6, "release")]
    out = _segment(v, t, words, _pinching(t))
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert segs[1].source == "motion" and abs(segs[1].t_start - 1.75) < 0.15
    assert any("after the hand closed and set off" in o.message for o in out
               if not isinstance(o, Segment))
    out = _segment(v, t, words)  # the aperture not known
    assert [s.t_start for s in out if isinstance(s, Segment) and s.discrete][0] == t_late
    t, v = _two_cycles()  # the same after a missed release, which the late grasp completes
    t_late = float(fu.slowdowns(t, v)[4, 1]) + 0.2
    out = _segment(v, t, [(1.8, "grasp"), (t_late, "grasp"), (11.6, "release")], _pinching(t))
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    assert [s.source for s in segs if s.discrete] == ["voice", "motion", "motion", "voice"]
    assert abs(segs[7].t_start - 8.75) < 0.15


def test_a_release_far_from_motion_that_stays_the_only_one_ends_the_cycle_flagged():
    """A hand that never rests (a real 10 fps demonstration's noisy speed): both words are far
    from any slow-down, and the cycle is still taught, both words flagged."""
    t = np.arange(0, 5, DT)
    v = 0.3 + 0.1 * np.sin(2 * np.pi * 3 * t)  # always moving
    out = _segment(v, t, [(1.5, "grasp"), (4.0, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert segs[1].flagged and segs[-1].flagged and segs[-1].t_start == 4.0
    assert not any(getattr(o, "kind", None) == "unfinished_cycle" for o in out)


def _two_cycles() -> tuple[np.ndarray, np.ndarray]:
    """`_cycle` twice, the second 7 s later: the rest between them is one slow-down."""
    t, v = _cycle()
    return np.r_[t, t + 7.0], np.r_[v, v]


def _kinds(out: list) -> list[str]:
    return [str(o.kind) for o in out if not isinstance(o, Segment)]


def test_a_move_with_a_place_and_a_pick_in_it_is_two_missed_words():
    t, v = _two_cycles()
    spans = fu.slowdowns(t, v)
    assert len(fu.between(spans, 1.8, 11.6)) == 3  # release 0, the rest, grasp 1
    r, g = fu.missing_release_and_grasp(spans, 1.8, 11.6)
    assert 5.2 - fu.RELEASE_BEFORE_S - 0.1 <= r <= 5.2
    assert 8.7 <= g <= 8.7 + fu.GRASP_AFTER_S + 0.1
    assert fu.missing_release_and_grasp(spans, 1.8, 4.6) is None  # a move as it should be


def test_a_reach_holding_a_pick_and_a_place_is_an_unheard_cycle():
    t, v = _two_cycles()
    spans = fu.slowdowns(t, v)
    assert fu.unheard_cycle(spans, 4.6, 8.8) == 0  # one rest: a reach
    assert fu.unheard_cycle(spans, 0.0, 8.8) == 3  # grasp, release and the rest of cycle 0
    assert fu.unheard_cycle(spans, 4.6, t[-1]) == 3  # cycle 1 after the last release


def test_the_release_and_the_next_grasp_both_missed_are_completed():
    t, v = _two_cycles()
    out = _segment(v, t, [(1.8, "grasp"), (11.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    assert [s.cycle for s in segs] == [0] * 5 + [1] * 5
    motion = [(s.label, s.t_start) for s in segs if s.source == "motion"]
    assert [m[0] for m in motion] == ["release", "grasp"]
    assert abs(motion[0][1] - 5.15) < 0.15 and abs(motion[1][1] - 8.75) < 0.15
    assert _kinds(out).count("motion_completed") == 2


def test_a_cycle_with_neither_word_heard_is_reported_and_not_learned_as_a_reach():
    t, v = _two_cycles()
    out = _segment(v, t, [(8.8, "grasp"), (11.6, "release")])
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["grasp", "move", "position", "release"]
    assert _kinds(out) == ["unheard_cycle"]
    out = _segment(v, t, [(1.8, "grasp"), (4.6, "release")])  # the last cycle unheard
    assert [s.label for s in out if isinstance(s, Segment)] == ["reach", "grasp", "move",
                                                                 "position", "release"]
    assert _kinds(out) == ["unheard_cycle"]
    assert "say grasp and release again" in out[-1].message


def test_one_pause_in_a_reach_or_in_a_move_is_not_a_missed_cycle():
    """A rest and a hesitation in the reach, a pause while carrying: one cycle, as heard."""
    t = np.arange(0, 9, DT)
    v = (_bump(t, 0.5, 0.6, 0.5) + _bump(t, 1.5, 0.6, 0.5)  # reach, a 0.4 s stop, reach
         + _bump(t, 2.8, 0.7, 0.6) + _bump(t, 3.9, 0.7, 0.6)  # move, a 0.4 s stop, move
         + _bump(t, 4.55, 0.65, 0.1) + _bump(t, 6.0, 1.1, 0.5))  # position, retreat
    spans = fu.slowdowns(t, v)
    assert len(fu.between(spans, 0.0, 2.4)) == 1  # the hesitation in the reach
    assert len(fu.between(spans, 2.4, 5.6)) == 1  # the pause in the move
    out = _segment(v, t, [(2.4, "grasp"), (5.6, "release")])
    assert [s.label for s in out if isinstance(s, Segment)] == ["reach", "grasp", "move",
                                                                 "position", "release"]
    assert _kinds(out) == []


def _pinching(t: np.ndarray) -> np.ndarray:
    """Aperture of a hand that shapes itself while it reaches (half closed at 1.2 s for
    0.1 s), closes at each grasp (1.9 s, 8.9 s) and opens after each release (5.6 s, 12.6 s)."""
    ap = np.full(len(t), 0.08)
    for t0 in (0.0, 7.0):
        ap[(t >= t0 + 1.2) & (t < t0 + 1.3)] = 0.05
        ap[(t >= t0 + 1.9) & (t < t0 + 5.6)] = 0.045
    return ap


def test_holds_are_where_the_hand_closed():
    t, _ = _two_cycles()
    h = fu.holds(t, _pinching(t))
    assert len(h) == 4  # two pre-shapes, two holds
    assert abs(h[1, 0] - 1.9) < 0.05 and abs(h[1, 1] - 5.6) < 0.05
    assert not len(fu.holds(t, np.full(len(t), 0.08)))  # a hand that never closes
    assert not len(fu.holds(t, 0.08 + 0.004 * np.sin(t)))  # ... only jitters
    assert not len(fu.holds(t, np.zeros(len(t))))  # the aperture not known


def test_a_cycle_with_neither_word_heard_is_placed_where_the_hand_closed():
    t, v = _two_cycles()
    out = _segment(v, t, [(8.8, "grasp"), (11.6, "release")], _pinching(t))
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    motion = [(s.label, s.t_start) for s in segs if s.source == "motion"]
    assert [m[0] for m in motion] == ["grasp", "release"]
    assert abs(motion[0][1] - 1.75) < 0.15 and abs(motion[1][1] - 5.15) < 0.15
    assert "unheard_cycle" not in _kinds(out)
    out = _segment(v, t, [(1.8, "grasp"), (4.6, "release")], _pinching(t))  # the last one
    assert [s.label for s in out if isinstance(s, Segment)] == ["reach", "grasp", "move",
                                                                 "position", "release"] * 2
    assert _kinds(out).count("motion_completed") == 2


def test_with_no_word_heard_at_all_the_cycles_the_hand_shows_are_placed():
    """A microphone that hears nothing (muted, too far, too noisy) loses no demonstration the
    aperture shows, even a single cycle; a hand that never closes still gives only the
    report."""
    t, v = _two_cycles()
    out = _segment(v, t, [], _pinching(t))
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    assert {s.source for s in segs if s.discrete} == {"motion"}
    starts = [s.t_start for s in segs if s.discrete]
    assert np.allclose(starts, [1.75, 5.15, 8.75, 12.15], atol=0.15)
    assert _kinds(out) == ["motion_completed"] * 4
    t, v = _cycle()  # one cycle: two slow-downs, too few for the speed alone
    out = _segment(v, t, [], _pinching(t))
    assert [s.label for s in out if isinstance(s, Segment)] == ["reach", "grasp", "move",
                                                                 "position", "release"]
    t, v = _two_cycles()
    out = _segment(v, t, [], np.full(len(t), 0.08))
    assert not [o for o in out if isinstance(o, Segment)]
    assert _kinds(out) == ["unheard_cycle"]


def _carried_with_two_pauses() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One cycle whose move stops twice for 0.5 s (a careful carry), and the aperture of a
    hand open in the reach that closes at the grasp (1.9 s) and opens after the release
    (7.3 s): rest, reach 0.5-1.7, still to 2.4, move 2.4-3.2, pause, 3.7-4.5, pause, 5.0-5.8
    and its approach, still 6.45-7.2, retreat 7.2-8.3."""
    t = np.arange(0, 9, DT)
    v = (_bump(t, 0.5, 1.2, 0.5) + _bump(t, 2.4, 0.8, 0.6) + _bump(t, 3.7, 0.8, 0.6)
         + _bump(t, 5.0, 0.8, 0.6) + _bump(t, 5.75, 0.7, 0.1) + _bump(t, 7.2, 1.1, 0.5))
    ap = np.where((t >= 1.9) & (t < 7.3), 0.045, 0.08)
    return t, v, ap


def test_pauses_while_carrying_a_closed_hand_are_not_a_place_and_a_pick():
    """By the speed alone the two pauses are a place and a pick whose words were missed, and
    the cycle was split in two: a fabricated release, reach and grasp while the hand held
    the object all along. The aperture says it never let go."""
    t, v, ap = _carried_with_two_pauses()
    spans = fu.slowdowns(t, v)
    assert fu.missing_release_and_grasp(spans, 1.8, 6.6) is not None  # what the speed says
    out = _segment(v, t, [(1.8, "grasp"), (6.6, "release")], ap)
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"]
    assert all(s.source == "voice" for s in segs) and _kinds(out) == []


def test_a_missed_release_and_grasp_are_completed_where_the_hand_opened_between():
    t, v = _two_cycles()
    out = _segment(v, t, [(1.8, "grasp"), (11.6, "release")], _pinching(t))
    segs = [o for o in out if isinstance(o, Segment)]
    assert [s.label for s in segs] == ["reach", "grasp", "move", "position", "release"] * 2
    assert [s.label for s in segs if s.source == "motion"] == ["release", "grasp"]


def test_let_go_decides_only_where_the_hand_visibly_closes():
    closed, open_ = np.full(50, 0.045), np.full(50, 0.08)
    assert not fu.let_go(closed, closed, 0.08)  # stayed closed
    assert fu.let_go(closed, open_, 0.08)  # opened between
    assert fu.let_go(open_, open_, 0.08)  # never visibly closed: cannot tell
    assert fu.let_go(closed, closed, None)  # no open aperture known from the reach
    assert fu.let_go(np.full(50, np.nan), closed, 0.08)  # aperture not known
    assert fu.open_aperture(np.r_[np.full(40, 0.08), np.full(10, 0.04)]) == 0.08
    assert fu.open_aperture(np.array([0.08, np.nan])) is None
