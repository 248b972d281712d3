"""Features, subsequence DTW and the enrollment file: pure, on synthetic arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd_daemon.errors import InputError
from lfd_daemon.voice import enrollment
from lfd_daemon.voice.dtw import SubsequenceDTW, best_scores
from lfd_daemon.voice.features import N_MELS, MelStream, mel


def test_streamed_features_equal_one_call() -> None:
    x = np.random.default_rng(0).normal(0, 3000, 16000).astype(np.int16)
    ms = MelStream()
    parts = [ms.feed(x[a : a + n]) for a, n in zip(range(0, 16000, 777), [777] * 30,
                                                    strict=False)]
    np.testing.assert_allclose(np.concatenate(parts), mel(x), rtol=1e-9)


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
