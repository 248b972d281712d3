"""Motion skills (pure): shape error, a demonstration from a track, scaling without mirroring."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.skills import DmpParams
from lfd_daemon.skills.motion import TrackRules, from_dict, learn_motion, to_dict, track_demo
from lfd_daemon.skills.shape import chord_overshoot, shape_error, similarity_align
from lfd_daemon.synth.path import min_jerk

PARAMS = DmpParams()
EYE = np.eye(4)


def _s_path(n: int, start, goal, amp: float = 0.2) -> np.ndarray:
    """An S from start to goal, across in the vertical plane through the chord."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    u = min_jerk(np.linspace(0, 1, n))
    d = goal - start
    up = np.array([0, 0, 1.0]) - d * d[2] / (d @ d)
    up /= np.linalg.norm(up)
    return start + u[:, None] * d + (amp * np.linalg.norm(d) * np.sin(2 * np.pi * u))[:, None] * up


def _track(pos: np.ndarray, fps: float = 30.0, rest: int = 20) -> np.ndarray:
    """trajectory.csv rows: the path with rests before and after."""
    p = np.vstack([np.repeat(pos[:1], rest, 0), pos, np.repeat(pos[-1:], rest, 0)])
    t = np.arange(len(p)) / fps
    v = np.gradient(p, t, axis=0)
    return np.column_stack([t, p, v, np.ones(len(p))])


def test_shape_error_ignores_place_size_turn_and_timing_but_not_the_shape():
    rng = np.random.default_rng(0)
    a = _s_path(300, [0, 0, 0], [0.3, 0, 0])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    b = 2.5 * a[::-1][::-1] @ q.T + [1, 2, 3]
    warped = _s_path(300, [0, 0, 0], [0.3, 0, 0])[np.sort(rng.choice(300, 150, replace=False))]
    assert shape_error(b, a) < 1e-6 and shape_error(warped, a) < 0.01
    np.testing.assert_allclose(similarity_align(a, b), b, atol=1e-9)
    # (a plane curve's mirror image is a turn in 3-D, so it counts as the same shape)
    assert shape_error(a * [1, 1, -1], a) < 1e-9
    u = np.linspace(0, 1, 300)
    c_path = np.column_stack([0.3 * u, 0 * u, 0.06 * np.sin(np.pi * u)])
    assert shape_error(c_path, a) > 0.05
    assert shape_error(_s_path(300, [0, 0, 0], [0.3, 0, 0], amp=0.23), a) > 0.005


def test_chord_overshoot():
    p = np.array([[0, 0, 0], [0.5, 0.2, 0], [1.1, 0, 0], [1.0, 0, 0]])
    assert chord_overshoot(p, [0, 0, 0], [1, 0, 0]) == pytest.approx(0.1)
    assert chord_overshoot(p[[0, 1, 3]], [0, 0, 0], [1, 0, 0]) == 0.0


def test_track_demo_trims_the_rests_and_bridges_short_gaps():
    path = _s_path(60, [0.1, 0.0, 0.6], [0.35, 0.02, 0.65])
    tr = _track(path)
    tr[40:43, 1:7], tr[40:43, 7] = np.nan, 0  # a short gap in the middle
    demo = track_demo(tr, EYE, 200, TrackRules())
    assert demo.pos.shape == (200, 3) and demo.t_s[0] == 0.0
    assert 1.6 < demo.duration_s < 2.3  # the 2 s motion, not the 3.3 s track
    assert shape_error(demo.pos, path) < 0.02
    assert np.linalg.norm(demo.pos[0] - path[0]) < 0.01
    assert np.linalg.norm(demo.pos[-1] - path[-1]) < 0.01


def test_track_demo_refuses_empty_still_and_short_tracks():
    path = _s_path(60, [0.1, 0.0, 0.6], [0.35, 0.02, 0.65])
    with pytest.raises(InputError, match="empty"):
        track_demo(np.zeros((0, 8)), EYE, 200, TrackRules())
    still = _track(np.repeat(path[:1], 30, 0))
    with pytest.raises(InputError, match="hardly moves"):
        track_demo(still, EYE, 200, TrackRules())
    few = _track(path)
    few[5:, 7] = 0
    with pytest.raises(InputError, match="valid samples"):
        track_demo(few, EYE, 200, TrackRules())
    with pytest.raises(InputError, match="lasts"):
        track_demo(_track(path, fps=400.0, rest=5), EYE, 200, TrackRules(min_duration_s=0.25))
    # the window of the start/stop words keeps only its part
    tr = _track(path)
    demo = track_demo(tr, EYE, 200, TrackRules(), window_s=(0.0, 1.2))
    assert demo.duration_s < 0.6


def _learned(n_demos: int) -> tuple:
    rng = np.random.default_rng(3)
    demos = []
    for _ in range(n_demos):
        start = np.array([0.4, -0.15, 0.25]) + rng.uniform(-0.03, 0.03, 3)
        goal = np.array([0.45, 0.15, 0.25]) + rng.uniform(-0.03, 0.03, 3)
        demos.append(track_demo(_track(_s_path(60, start, goal)), EYE, 200, TrackRules()))
    return learn_motion("s", demos, PARAMS), demos


@pytest.mark.parametrize("goal", [(0.55, 0.2, 0.35), (0.15, 0.2, 0.35), (0.35, 0.2, 0.2),
                                  (0.35, -0.2, 0.35), (0.36, -0.19, 0.2)])
def test_scaling_turns_and_scales_the_shape_never_mirrors_or_blows_up(goal):
    """Longer, reversed in x, zero in z, zero in y, and under the 2 cm of the canonical frame's
    fallback: the same shape (similarity), no overshoot, a size bounded by the displacement."""
    sk, demos = _learned(3)
    start = np.array([0.35, -0.2, 0.2])
    goal = np.asarray(goal, float)
    ref = sk.rollout(demos[0].pos[0], demos[0].pos[-1]).pos
    ro = sk.rollout(start, goal).pos
    assert np.linalg.norm(ro[-1] - goal) < 2e-3
    span = np.linalg.norm(goal - start)
    if span >= 0.02:
        assert shape_error(ro, ref) < 5e-3  # the settling tail: 1 mm, whatever the size
        assert chord_overshoot(ro, start, goal) < 0.05
    assert np.abs(ro - start).max() < 2.0 * max(span, 0.02)


def test_file_round_trip_and_incremental_absorption():
    sk, demos = _learned(3)
    back = from_dict(to_dict({"s": sk}), "f")["s"]
    np.testing.assert_array_equal(back.weights, sk.weights)
    assert back.count == 3
    one = learn_motion("s", demos[:2], PARAMS)
    again = learn_motion("s", demos[2:], PARAMS, from_dict(to_dict({"s": one}), "f")["s"])
    np.testing.assert_allclose(again.weights, sk.weights, rtol=1e-9, atol=1e-9)
    with pytest.raises(InputError, match="not a motion skills file"):
        from_dict({"format": "x"}, "f")
    bad = to_dict({"s": sk})
    bad["skills"]["s"]["count"] = 7
    with pytest.raises(InputError, match="malformed"):
        from_dict(bad, "f")


def test_voice_window_is_the_first_start_to_the_next_stop(tmp_path):
    import json

    from lfd_daemon.commands.motion import voice_window

    assert voice_window(tmp_path) is None  # no voice.jsonl
    ev = [("stop", 0.5), ("start", 1.0), ("grasp", 1.5), ("start", 2.0), ("stop", 3.0)]
    (tmp_path / "voice.jsonl").write_text("".join(
        json.dumps({"word": w, "t_start": t, "t_end": t + 0.3}) + "\n" for w, t in ev))
    assert voice_window(tmp_path) == (1.0, 3.0)
    (tmp_path / "voice.jsonl").write_text(json.dumps({"word": "start", "t_start": 1.0}) + "\n")
    assert voice_window(tmp_path) is None  # never stopped: the whole track
    (tmp_path / "voice.jsonl").write_text("{not json\n")
    with pytest.raises(InputError, match="malformed voice events"):
        voice_window(tmp_path)
