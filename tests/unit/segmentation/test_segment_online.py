"""OnlineSegmenter on analytic pick-and-place paths, noisy and Kalman-filtered at 30 Hz."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd_daemon.config import KalmanConfig, SegmentationConfig
from lfd_daemon.filtering.kalman import HandKalman
from lfd_daemon.messages import HandState, Notice, Segment, VoiceEvent
from lfd_daemon.segmentation import OnlineSegmenter, move_position_boundary

FPS = 30.0


@dataclass(frozen=True)
class Stroke:
    """A minimum-jerk stroke from p0 to p1 over [t0, t1], with an optional lift (−y is up)."""

    t0: float
    t1: float
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    lift_m: float = 0.0


@dataclass
class Demo:
    strokes: list[Stroke]
    words: list[tuple[str, float]]  # (event, onset)
    t_end: float
    gaps: list[tuple[float, float]] = field(default_factory=list)  # hand not detected

    def pos(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        out = np.tile(np.array(self.strokes[0].p0), (t.size, 1))
        for s in self.strokes:
            u = np.clip((t - s.t0) / (s.t1 - s.t0), 0.0, 1.0)[:, None]
            blend = 10 * u**3 - 15 * u**4 + 6 * u**5
            p = np.array(s.p0) + blend * (np.array(s.p1) - np.array(s.p0))
            p[:, 1] -= s.lift_m * np.sin(np.pi * u[:, 0])
            out = np.where((t >= s.t0)[:, None], p, out)
        return out

    def onset(self, word: str, k: int = 0) -> float:
        return [t for w, t in self.words if w == word][k]


def cycle(t0: float, start, obj, above, place, retreat, pause_s: float = 0.8):
    """reach, pause (grasp), move with lift, slow final approach, pause (release), retreat."""
    t_reach, t_move, t_appr = t0 + 0.6, t0 + 2.1, t0 + 3.3
    t_place = t_appr + 1.2
    t_release = t_place + pause_s - 0.1
    strokes = [
        Stroke(t_reach, t_reach + 1.0, start, obj),
        Stroke(t_move, t_move + 1.2, obj, above, lift_m=0.05),
        Stroke(t_appr, t_appr + 1.2, above, place),
        Stroke(t_release + 0.2, t_release + 1.2, place, retreat),
    ]
    return strokes, [("grasp", t0 + 1.85), ("release", t_release)], t_release + 1.2


def one_cycle(pause_s: float = 0.8) -> Demo:
    strokes, words, t_end = cycle(0.0, (-0.15, 0.05, 0.85), (0.0, 0.10, 0.80),
                                  (0.25, 0.0, 0.75), (0.25, 0.05, 0.75), (0.1, -0.05, 0.85),
                                  pause_s)
    return Demo(strokes, words, t_end + 0.5)


def two_cycles() -> Demo:
    s1, w1, t1 = cycle(0.0, (-0.15, 0.05, 0.85), (0.0, 0.10, 0.80), (0.25, 0.0, 0.75),
                       (0.25, 0.05, 0.75), (0.1, -0.05, 0.85))
    s2, w2, t2 = cycle(t1, (0.1, -0.05, 0.85), (-0.1, 0.12, 0.9), (-0.2, 0.0, 0.7),
                       (-0.2, 0.06, 0.7), (0.0, 0.0, 0.8), pause_s=1.2)
    return Demo(s1 + s2, w1 + w2, t2 + 0.5)


def hand_states(demo: Demo, seed: int, noise: float = 1.0) -> list[HandState]:
    """Noisy 30 Hz observations (jittered stamps, depth noise growing with z²), filtered.

    At `noise` = 1 the noise is the RealSense-like default of KalmanConfig (2-3 mm per axis).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.2, demo.t_end, 1 / FPS) + rng.uniform(-0.003, 0.003)
    truth = demo.pos(t)
    std = np.empty_like(truth)
    std[:, :2] = 0.002 * truth[:, 2:]
    std[:, 2] = 0.004 * truth[:, 2] ** 2
    std *= noise
    z = truth + std * rng.standard_normal(truth.shape)
    kf = HandKalman(KalmanConfig(), 1)
    states = []
    for i, ti in enumerate(t):
        hidden = any(a <= ti < b for a, b in demo.gaps)
        out = kf.step(ti, None if hidden else z[i : i + 1], std[i : i + 1])
        p, v = out.pos[0], out.vel[0]
        states.append(HandState(i, ti, out.valid, p, v, np.tile(p, (21, 1)), out.coasting))
    return states


def event(word: str, t: float) -> VoiceEvent:
    return VoiceEvent(word, t, t + 0.4, t, 0.9, "transcript")


def run(states: list[HandState], words: list[tuple[str, float]], delay_s: float | None = 0.0,
        cfg: SegmentationConfig | None = None) -> list[Segment | Notice]:
    """Feed states and events; an event arrives `delay_s` after its onset (None: all first)."""
    seg = OnlineSegmenter(cfg or SegmentationConfig())
    out: list[Segment | Notice] = []
    queue = sorted(words, key=lambda w: w[1])
    if delay_s is None:
        for w, t in queue:
            out += seg.on_voice(event(w, t))
        queue = []
    for s in states:
        out += seg.on_state(s)
        while queue and queue[0][1] + delay_s <= s.t:
            w, t = queue.pop(0)
            out += seg.on_voice(event(w, t))
    for w, t in queue:
        out += seg.on_voice(event(w, t))
    return out + seg.finish()


def segments(out: list[Segment | Notice]) -> list[Segment]:
    return [o for o in out if isinstance(o, Segment)]


def notices(out: list[Segment | Notice]) -> list[str]:
    return [o.kind for o in out if isinstance(o, Notice)]


def truth_boundary(demo: Demo, k: int = 0) -> float:
    t = np.arange(demo.onset("grasp", k), demo.onset("release", k), 1e-3)
    return move_position_boundary(t, demo.pos(t))


def check_cycle(segs: list[Segment], demo: Demo, k: int, states: list[HandState],
                rms_max_m: float = 0.004) -> float:
    """Boundaries and samples of cycle k; returns the move/position boundary error (s)."""
    reach, grasp, move, position, release = segs
    assert all(s.cycle == k for s in segs)
    tg, tr = demo.onset("grasp", k), demo.onset("release", k)
    assert grasp.t_start == grasp.t_end == tg and release.t_start == release.t_end == tr
    assert reach.t_end == tg and move.t_start == tg and position.t_end == tr
    assert move.t_end == position.t_start
    for s in (reach, move, position):
        assert s.t_s is not None and s.pos is not None and s.vel is not None
        assert s.pos.shape == s.vel.shape == (len(s.t_s), 3)
        assert s.t_start - 1e-9 <= s.t_s[0] <= s.t_start + 1 / FPS
        assert s.t_end - 1 / FPS <= s.t_s[-1] <= s.t_end + 1e-9
        rms = np.sqrt(np.mean(np.sum((s.pos - demo.pos(s.t_s)) ** 2, axis=1)))
        assert rms < rms_max_m  # the smoothed samples follow the true path
    assert position.pos is not None
    assert np.linalg.norm(position.pos[-1] - demo.pos(np.array([tr]))[0]) < 2.5 * rms_max_m
    n_window = sum(tg <= s.t <= tr for s in states)
    assert len(move.t_s) + len(position.t_s) == n_window + 1  # the split sample is shared
    return abs(move.t_end - truth_boundary(demo, k))


LABELS = ["reach", "grasp", "move", "position", "release"]


@pytest.mark.parametrize("noise", [1.0, 3.0])
def test_one_cycle_order_and_boundary(figures, noise) -> None:
    demo = one_cycle()
    errors = []
    for seed in range(5):
        states = hand_states(demo, seed, noise)
        out = run(states, demo.words)
        segs = segments(out)
        assert [s.label for s in segs] == LABELS
        assert notices(out) == []
        errors.append(check_cycle(segs, demo, 0, states, 0.004 * noise))
    figures.record(f"move_position_err_max_noise{noise:g}", max(errors), "s", "<= 0.15")
    assert max(errors) <= 0.15


def test_two_cycles_give_ten_segments(figures) -> None:
    demo = two_cycles()
    states = hand_states(demo, 7)
    segs = segments(run(states, demo.words))
    assert [s.label for s in segs] == LABELS * 2
    errors = [check_cycle(segs[5 * k : 5 * k + 5], demo, k, states) for k in range(2)]
    assert segs[5].t_start == demo.onset("release", 0)  # reach 2 starts at the last release
    figures.record("move_position_err_2cycles", max(errors), "s", "<= 0.15")
    assert max(errors) <= 0.15


def test_each_segment_is_emitted_when_its_end_is_known() -> None:
    demo = one_cycle()
    seg = OnlineSegmenter(SegmentationConfig())
    words = dict(demo.words)
    when: dict[str, float] = {}
    for s in hand_states(demo, 0):
        for w, t in list(words.items()):
            if t <= s.t:
                when.update((o.label, s.t) for o in segments(seg.on_voice(event(w, t))))
                del words[w]
        when.update((o.label, s.t) for o in segments(seg.on_state(s)))
    assert seg.finish() == []
    for label in LABELS:
        end = demo.onset("grasp" if label in ("reach", "grasp") else "release")
        assert end <= when[label] <= end + 1.5 / FPS


def test_pause_before_release_does_not_shorten_position() -> None:
    short, long_ = one_cycle(pause_s=0.3), one_cycle(pause_s=2.0)
    splits = []
    for demo in (short, long_):
        segs = segments(run(hand_states(demo, 3), demo.words))
        move, position = segs[2], segs[3]
        assert position.t_end == demo.onset("release")
        assert position.t_s is not None and position.t_s[-1] > demo.onset("release") - 1 / FPS
        splits.append(move.t_end)
        assert abs(move.t_end - truth_boundary(demo)) <= 0.15
    assert abs(splits[0] - splits[1]) <= 0.1  # the same motion splits at the same place
    assert truth_boundary(short) == pytest.approx(truth_boundary(long_), abs=2e-3)


@pytest.mark.parametrize("delay_s", [None, 0.2, 1.0, 2.5])
def test_late_voice_events_give_the_same_segments(delay_s) -> None:
    demo = two_cycles()
    states = hand_states(demo, 5)
    ref, out = run(states, demo.words, 0.0), run(states, demo.words, delay_s)
    assert [(s.label, s.t_start, s.t_end, s.cycle) for s in segments(out)] == \
        [(s.label, s.t_start, s.t_end, s.cycle) for s in segments(ref)]
    for a, b in zip(segments(out), segments(ref), strict=True):
        for x, y in ((a.t_s, b.t_s), (a.pos, b.pos), (a.vel, b.vel)):
            assert (x is None and y is None) or np.array_equal(x, y)
    assert notices(out) == notices(ref) == []


def test_release_without_grasp_restarts_the_cycle() -> None:
    demo = one_cycle()
    states = hand_states(demo, 0)
    out = run(states, [("release", 1.0)] + demo.words)
    assert notices(out) == ["release_without_grasp"]
    segs = segments(out)
    assert [s.label for s in segs] == LABELS
    assert segs[0].t_start == 1.0 and all(s.cycle == 0 for s in segs)


def test_grasp_twice_keeps_the_first() -> None:
    demo = one_cycle()
    states = hand_states(demo, 0)
    out = run(states, demo.words + [("grasp", 3.0)])
    assert notices(out) == ["duplicate_grasp"]
    segs = segments(out)
    assert [s.label for s in segs] == LABELS
    assert segs[1].t_start == demo.onset("grasp")


def test_keyword_before_the_previous_event_is_dropped() -> None:
    demo = one_cycle()
    states = hand_states(demo, 0)
    seg = OnlineSegmenter(SegmentationConfig())
    out: list[Segment | Notice] = []
    for s in states:
        out += seg.on_state(s)
    out += seg.on_voice(event("grasp", demo.onset("grasp")))
    out += seg.on_voice(event("release", demo.onset("grasp") - 0.5))  # heard after, said before
    out += seg.on_voice(event("release", demo.onset("release")))
    out += seg.finish()
    assert notices(out) == ["out_of_order"]
    assert [s.label for s in segments(out)] == LABELS


def test_unknown_words_and_bad_times_are_reported() -> None:
    demo = one_cycle()
    seg = OnlineSegmenter(SegmentationConfig())
    out = seg.on_voice(VoiceEvent("wave", 1.0, 1.2, 1.0, 0.9, "transcript"))
    out += seg.on_voice(event("grasp", float("nan")))
    for w, t in demo.words:
        out += seg.on_voice(event(w, t))
    states = hand_states(demo, 0)
    out += seg.on_state(states[3]) + seg.on_state(states[2])  # a state from the past
    for s in states[4:]:
        out += seg.on_state(s)
    out += seg.finish()
    assert notices(out) == ["unknown_word", "bad_time", "stale_state"]
    assert [s.label for s in segments(out)] == LABELS


def test_track_lost_briefly_mid_move_is_bridged() -> None:
    demo = one_cycle()
    demo.gaps = [(2.5, 3.0)]  # longer than the filter coasts, shorter than max_gap_s
    states = hand_states(demo, 1)
    assert any(not s.valid for s in states)
    out = run(states, demo.words)
    assert notices(out) == ["track_lost"]
    segs = segments(out)
    assert [s.label for s in segs] == LABELS
    assert segs[2].t_s is not None and segs[3].t_s is not None
    t_s = np.r_[segs[2].t_s, segs[3].t_s[1:]]
    pos = np.vstack([segs[2].pos, segs[3].pos[1:]])
    assert 0.15 < np.max(np.diff(t_s)) < 0.3  # the filter coasted 0.3 s of the 0.5 s gap
    assert np.max(np.linalg.norm(pos - demo.pos(t_s), axis=1)) < 0.02


def test_track_lost_long_mid_move_drops_move_and_position() -> None:
    demo = one_cycle()
    demo.gaps = [(2.3, 4.0)]
    out = run(hand_states(demo, 1), demo.words)
    assert notices(out) == ["track_lost", "track_gap"]
    assert [s.label for s in segments(out)] == ["reach", "grasp", "release"]


def test_words_without_a_track() -> None:
    demo = one_cycle()
    demo.gaps = [(0.0, demo.t_end)]
    out = run(hand_states(demo, 0), demo.words)
    assert notices(out) == ["no_track", "no_track"]
    assert [s.label for s in segments(out)] == ["grasp", "release"]


def test_track_lost_before_grasp_restarts_the_reach() -> None:
    demo = one_cycle()
    demo.gaps = [(0.5, 1.0)]
    states = hand_states(demo, 0)
    out = run(states, demo.words)
    assert notices(out) == ["track_lost"]
    reach = segments(out)[0]
    back = min(s.t for s in states if s.t >= 1.0)
    assert reach.t_start == back and reach.t_s is not None and reach.t_s[0] == back


def test_unfinished_cycle_is_reported_at_the_end() -> None:
    demo = one_cycle()
    out = run(hand_states(demo, 0), demo.words[:1])
    assert notices(out) == ["unfinished_cycle"]
    assert [s.label for s in segments(out)] == ["reach", "grasp"]


def test_history_is_bounded() -> None:
    cfg = SegmentationConfig(max_window_s=2.0)
    seg = OnlineSegmenter(cfg)
    out: list[Segment | Notice] = []
    for i in range(300):
        p = np.array([0.0, 0.0, 0.8])
        out += seg.on_state(HandState(i, i / FPS, True, p, np.zeros(3), np.tile(p, (21, 1)),
                                      False))
    assert notices(out) == ["window_truncated"]
    assert len(seg._states) <= 2.0 * FPS + 2
    out = seg.on_voice(event("grasp", 9.0)) + seg.on_state(
        HandState(300, 10.0, True, p, np.zeros(3), np.tile(p, (21, 1)), False))
    reach = segments(out)[0]
    assert reach.t_start >= 9.0 - 2.0 - 1 / FPS


GRAMMAR = re.compile(r"^((reach )?grasp ((move position )?release ))*((reach )?grasp )?$")


def _assert_grammar(segs: list[Segment]) -> None:
    """MTM order, times and cycles that never go back, finite samples."""
    assert GRAMMAR.match("".join(s.label + " " for s in segs))
    for a, b in zip(segs, segs[1:], strict=False):
        assert a.t_start <= a.t_end <= b.t_start
        assert a.cycle <= b.cycle
    for s in segs:
        if s.pos is not None:
            assert np.isfinite(s.pos).all() and np.isfinite(s.vel).all()


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_any_stream_keeps_the_grammar(data) -> None:
    n = data.draw(st.integers(5, 60))
    flags = data.draw(st.lists(st.sampled_from(["ok", "coast", "lost", "nan"]),
                               min_size=n, max_size=n))
    dts = data.draw(st.lists(st.sampled_from([1 / 30, 0.1, 0.0, 1.5]), min_size=n, max_size=n))
    words = data.draw(st.lists(st.tuples(st.sampled_from(["grasp", "release", "hello"]),
                                         st.floats(-1.0, 8.0), st.integers(0, n)), max_size=8))
    seg = OnlineSegmenter(SegmentationConfig())
    out: list[Segment | Notice] = []
    t = 0.0
    for i, (flag, dt) in enumerate(zip(flags, dts, strict=True)):
        t += dt
        p = np.full(3, np.nan) if flag == "nan" else np.array([0.01 * i, 0.0, 0.8])
        out += seg.on_state(HandState(i, t, flag != "lost", p, np.zeros(3),
                                      np.tile(p, (21, 1)), flag == "coast"))
        for w, onset, at in words:
            if at == i:
                out += seg.on_voice(VoiceEvent(w, onset, onset + 0.3, onset, 0.9, "test"))
    out += seg.finish()
    _assert_grammar(segments(out))


def _hostile_stream(seed: int) -> tuple[list[HandState], list[tuple[float, str, float]]]:
    """A hand that moves in bursts and pauses at random, is lost at random, opens and closes
    at random (or its aperture is unknown or NaN), with words at random onsets arriving late
    in any order: (states, [(onset, word, arrival)])."""
    rng = np.random.default_rng([77, seed])
    n = int(rng.integers(50, 900))
    t = np.cumsum(rng.uniform(0.01, 0.08, n))
    v = np.zeros(n)
    for _ in range(int(rng.integers(1, 12))):
        c, w, a = rng.uniform(0, t[-1]), rng.uniform(0.2, 1.5), rng.uniform(0.05, 0.8)
        v += a * np.exp(-0.5 * ((t - c) / (w / 4)) ** 2)
    x = np.cumsum(v * np.r_[0, np.diff(t)])
    ap = np.repeat(np.where(rng.random(9) < 0.5, 0.08, 0.045), n // 8 + 1)[:n]
    ap = [ap, np.where(rng.random(n) < 0.1, np.nan, ap), np.zeros(n)][int(rng.integers(3))]
    lost = rng.random(n) < rng.choice([0.05, 0.4])
    states = []
    for i in range(n):
        lm = np.zeros((21, 3))
        lm[4, 0] = ap[i]  # the thumb tip; the index tip at 0
        p = np.full(3, np.nan) if lost[i] else np.array([x[i], 0.1 * np.sin(x[i]), 1.0])
        states.append(HandState(i, float(t[i]), not lost[i], p, np.zeros(3), lm, False))
    words = [(float(o), str(w), float(o + rng.uniform(0.0, 1.5)))
             for o, w in zip(rng.uniform(-1, t[-1] + 1, 10), rng.choice(["grasp", "release"], 10),
                             strict=True)][: int(rng.integers(0, 11))]
    return states, sorted(words, key=lambda w: w[2])


@pytest.mark.parametrize("seed", range(100))
def test_any_stream_keeps_the_grammar_with_fusion(seed) -> None:
    """Fusion's completions (one word, a pair, a whole cycle from the aperture) and its
    reports never break the segments' grammar or order, whatever the stream."""
    states, words = _hostile_stream(seed)
    seg = OnlineSegmenter(SegmentationConfig(), fusion=True)
    out: list[Segment | Notice] = []
    for s in states:
        while words and words[0][2] <= s.t:
            onset, w, _ = words.pop(0)
            out += seg.on_voice(VoiceEvent(w, onset, onset + 0.4, onset, 0.9, "test"))
        out += seg.on_state(s)
    for onset, w, _ in words:
        out += seg.on_voice(VoiceEvent(w, onset, onset + 0.4, onset, 0.9, "test"))
    out += seg.finish()
    _assert_grammar(segments(out))
