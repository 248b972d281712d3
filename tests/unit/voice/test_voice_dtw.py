"""Features, subsequence DTW and the enrollment file: pure, on synthetic arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.voice import enrollment
from lfd_daemon.voice.dtw import SubsequenceDTW, best_scores
from lfd_daemon.voice.features import (
    DELTA_N,
    N_MELS,
    REL_FLOOR_DB,
    DeltaStream,
    MelStream,
    level_floor,
    mel,
    with_deltas,
)


def test_streamed_features_equal_one_call() -> None:
    x = np.random.default_rng(0).normal(0, 3000, 16000).astype(np.int16)
    ms = MelStream()
    parts = [ms.feed(x[a : a + n]) for a, n in zip(range(0, 16000, 777), [777] * 30,
                                                    strict=False)]
    np.testing.assert_allclose(np.concatenate(parts), mel(x), rtol=1e-9)


def test_streamed_deltas_equal_one_call_a_lag_later() -> None:
    c = np.random.default_rng(4).normal(0, 1, (90, 12))
    ds = DeltaStream()
    parts = np.concatenate([ds.feed(c[a : a + n]) for a, n in ((0, 1), (1, 2), (3, 0), (3, 7),
                                                                 (10, 80))])
    assert parts.shape == (90 - DELTA_N, 24)
    np.testing.assert_allclose(parts, with_deltas(c)[: 90 - DELTA_N], atol=1e-12)
    ramp = np.arange(10.0)[:, None] * np.ones((1, 3))  # slope 1 per frame
    np.testing.assert_allclose(with_deltas(ramp)[DELTA_N:-DELTA_N, 3:], 1.0)
    both = with_deltas(np.concatenate([c[:30], ramp[:, :1].repeat(12, 1)]), np.array([30, 10]))
    np.testing.assert_allclose(both, np.concatenate([with_deltas(c[:30]),
                                                     with_deltas(ramp[:, :1].repeat(12, 1))]))


def test_level_floor_follows_the_loudest_frame() -> None:
    m = np.full((5, N_MELS), 1.0)
    m[2] = 1000.0
    assert level_floor(m) == pytest.approx(1000.0 * 10 ** (-REL_FLOOR_DB / 10))
    assert level_floor(m * 10) == pytest.approx(10 * level_floor(m))


def test_thresholds_widen_only_as_noise_nears_the_speech() -> None:
    from lfd_daemon.voice.engine_enrolled import WIDEN_BY, WIDEN_FROM_DB, widening

    assert widening(0.0, 1e6) == 1.0 and widening(1e6 * 10 ** (-WIDEN_FROM_DB / 10), 1e6) == 1.0
    assert widening(1e6 * 10 ** -3.5, 1e6) == pytest.approx(1 + (WIDEN_BY - 1) / 2)
    assert widening(1e6, 1e6) == pytest.approx(WIDEN_BY) and widening(1.0, 0.0) == WIDEN_BY


def _walk(rng, n, d=12):
    return np.cumsum(rng.normal(0, 1, (n, d)), axis=0)


@pytest.mark.parametrize("speed", [1.0, 0.6, 1.8])
def test_template_found_where_it_is_at_other_speeds(speed) -> None:
    rng = np.random.default_rng(1)
    tpl = _walk(rng, 40)
    idx = np.clip(np.round(np.arange(0, 40, speed)).astype(int), 0, 39)
    stream = np.concatenate([_walk(rng, 100) + 50, tpl[idx], _walk(rng, 80) - 50])
    scores, starts = SubsequenceDTW([tpl, _walk(rng, 30)]).feed(stream)
    end = int(np.argmin(scores[:, 0]))
    assert abs(end - (100 + len(idx) - 1)) <= 1
    assert abs(starts[end, 0] - 100) <= 1
    assert scores[end, 0] < 0.3 * scores[end, 1]


def test_feeding_in_pieces_equals_one_feed() -> None:
    rng = np.random.default_rng(2)
    tpls = [_walk(rng, 20), _walk(rng, 35)]
    x = _walk(rng, 200)
    a, sa = SubsequenceDTW(tpls).feed(x)
    d = SubsequenceDTW(tpls)
    parts = [d.feed(x[i : i + 17]) for i in range(0, 200, 17)]
    np.testing.assert_allclose(np.concatenate([p[0] for p in parts]), a)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), sa)
    assert best_scores(tpls, x).shape == (2,)


def test_enrollment_file_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(3)
    e = enrollment.Enrollment("xx", {"hop": "grasp", "stop": "release"},
                              tuple((f, rng.uniform(1, 1e6, (30, N_MELS)))
                                    for f in ("hop", "hop", "hop", "stop", "stop", "stop")),
                              {"hop": 3.5, "stop": 4.25})
    p = tmp_path / "e.json"
    enrollment.save(p, e)
    back = enrollment.load(p)
    assert back.language == "xx" and back.forms == e.forms and back.thresholds == e.thresholds
    for (f, a), (g, b) in zip(e.templates, back.templates, strict=True):
        assert f == g
        np.testing.assert_allclose(np.log(b + 0.1), np.log(a + 0.1), atol=1e-3)
    data = json.loads(p.read_text())
    data["keywords"][0]["takes"][0] = [1.0, 2.0]  # one frame's worth, not frames
    p.write_text(json.dumps(data))
    with pytest.raises(InputError, match="malformed"):
        enrollment.load(p)
