"""Online MTM segmentation on synthetic recordings with known truth, read through the `.db3`
path: boundaries against the truth file, with a transcript and through audio."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ORDER = ["reach", "grasp", "move", "position", "release"]


@pytest.fixture(scope="module")
def recordings(synthetic) -> dict[str, Path]:
    return synthetic


@pytest.fixture(scope="module")
def runs(synthetic_runs) -> dict[tuple[str, str], list[dict]]:
    return {key: json.loads((run / "segments.json").read_text())
            for key, run in synthetic_runs.items()}


def _truth(rec: Path) -> list[dict]:
    return json.loads(rec.with_suffix(".truth.json").read_text())["segments"]


def _by_cycle(segments: list[dict], label: str) -> list[dict]:
    return sorted((s for s in segments if s["label"] == label), key=lambda s: s["cycle"])


def _time(s: dict) -> float:
    return s["t"] if "t" in s else s["t_end"]


@pytest.mark.parametrize("voice, limit", [("transcript", 0.05), ("audio", 0.25)])
def test_grasp_and_release_at_the_keyword_onsets(recordings, runs, voice, limit, figures):
    worst = 0.0
    for name, rec in recordings.items():
        truth, ours = _truth(rec), runs[name, voice]
        for label in ("grasp", "release"):
            t_true, t_ours = _by_cycle(truth, label), _by_cycle(ours, label)
            assert len(t_ours) == len(t_true), (name, voice, label, ours)
            for a, b in zip(t_true, t_ours, strict=True):
                worst = max(worst, abs(a["t"] - b["t"]))
    figures.record(f"grasp/release error ({voice})", worst, "s", f"<= {limit}")
    assert worst <= limit


@pytest.mark.parametrize("voice", ["transcript", "audio"])
def test_move_position_boundary(recordings, runs, voice, figures):
    worst = 0.0
    for name, rec in recordings.items():
        truth, ours = _by_cycle(_truth(rec), "move"), _by_cycle(runs[name, voice], "move")
        assert len(ours) == len(truth)
        for a, b in zip(truth, ours, strict=True):
            worst = max(worst, abs(a["t_end"] - b["t_end"]))
    figures.record(f"move/position boundary error ({voice})", worst, "s", "<= 0.15")
    assert worst <= 0.15


def test_two_cycles_give_ten_segments_in_order(runs):
    for voice in ("transcript", "audio"):
        segs = runs["two", voice]
        assert [s["label"] for s in segs] == ORDER * 2, voice
        assert [s["cycle"] for s in segs] == [0] * 5 + [1] * 5
        assert all(_time(a) <= _time(b) for a, b in zip(segs, segs[1:], strict=False))
