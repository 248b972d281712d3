"""The typed contracts: each one survives JSON both ways, and a malformed one is refused with
the field named; the enums keep their one spelling (and the wire its bytes)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lfd_daemon.contracts import (
    Accuracy,
    EndedBy,
    EventKind,
    ExecuteSummary,
    Health,
    LatencyStats,
    LinkFigures,
    RecordSummary,
    SkillEvent,
    SkillFigures,
    Summary,
    TeleopFigures,
    TipDepth,
    from_json,
    to_json,
)
from lfd_daemon.messages import Notice, NoticeKind, Target, TargetKind, VoiceEvent
from lfd_daemon.session.runfiles import voice_record
from lfd_daemon.transport.codec import decode_target, encode_target

TELEOP = TeleopFigures(96, 1, 640, 97, 0, LinkFigures(True, 1, 4.7, 4.7), 3)
SUMMARY = Summary(
    session="/runs/x", source="recordings/synth_demo", mode="both", ended_by=EndedBy.SIGNAL,
    frames=97, frames_read=97, detection_rate=0.98, valid_rate=0.97,
    depth_sources={"depth": 90, "none": 7}, tracked_point="index_tip",
    tip_depth_m=TipDepth(0.5, 0.7, 0.61), voice_events=2,
    segments={"reach": 1, "grasp": 1}, skills={"reach": SkillFigures(1, 1e-4),
                                               "move": SkillFigures(1, None)},
    notices={"skill_rejected": 1}, latency={"hands": LatencyStats(20.5, 40.25)}, drops=0,
    rerun_frames_dropped=3, wall_s=6.6, teleop=TELEOP,
    accuracy=Accuracy(None, None, 0.0))
HEALTH = Health(node="daemon", mode="learn", session="/runs/x", uptime_s=1.5, frames=20,
                frames_dropped=0, voice_events=1, targets_sent=0, hands_p50_ms=None,
                frame_age_p50_ms=35.0, segments=2, skills={"reach": 1}, robot=None)


EXECUTE = ExecuteSummary("skills.json", [0.5, -0.1, 0.02], [0.45, 0.15, 0.02], False, 9.5,
                         [0.5, -0.1, 0.03], None, 0.004, None, [0.45, 0.15, 0.02], 0.001,
                         0.003)
RECORD = RecordSummary("rec.db3", 30, 15.0, True, 2.0, 2.1, None, 0.0, 0)


@pytest.mark.parametrize("obj", [SUMMARY, HEALTH, EXECUTE, RECORD, SkillEvent("move", 2), TELEOP,
                                 Notice(NoticeKind.TRACK_GAP, 4.8, "gap"),
                                 VoiceEvent("grasp", 2.4, 2.5, 2.4, 0.9, "vosk", "grab")])
def test_round_trip_through_json(obj):
    text = json.dumps(to_json(obj))
    assert from_json(type(obj), json.loads(text)) == obj


def test_summary_keys_are_the_files():
    d = to_json(SUMMARY)
    assert d["ended_by"] == "signal" and d["latency"]["hands"] == {"p50_ms": 20.5,
                                                                   "p99_ms": 40.25}
    assert d["accuracy"] == {"median_mm": None, "p95_mm": None, "valid_in_view": 0.0}
    assert from_json(Summary, {**d, "teleop": None, "accuracy": None}).teleop is None


@pytest.mark.parametrize("change, where", [
    (lambda d: d.update(frames="97"), "Summary.frames"),
    (lambda d: d.update(ended_by="bored"), "Summary.ended_by"),
    (lambda d: d["skills"]["reach"].update(demonstrations=1.5), "Summary.skills.reach"),
    (lambda d: d.update(extra=1), "unknown keys"),
    (lambda d: d.pop("drops"), "drops"),
])
def test_a_malformed_summary_names_its_field(change, where):
    d = to_json(SUMMARY)
    change(d)
    with pytest.raises((ValueError, TypeError), match=where):
        from_json(Summary, d)


def test_voice_record_is_the_voice_jsonl_line():
    ev = VoiceEvent("release", 5.3, 5.6, 5.3, 0.8, "pocketsphinx", "let go")
    assert voice_record(ev) == {"word": "release", "t_start": 5.3, "t_end": 5.6, "t": 5.3,
                                "conf": 0.8, "engine": "pocketsphinx"}


def test_enums_have_one_spelling():
    assert all(k.value == k.name.lower() for k in NoticeKind)
    assert {k.value for k in EventKind} == {"voice", "segment", "skill"}
    assert json.dumps({NoticeKind.SKILL_REJECTED: 1}) == '{"skill_rejected": 1}'


def test_target_kind_keeps_the_wire_bytes():
    assert [int(k) for k in TargetKind] == [1, 2, 3]
    t = Target(7, 12.5, TargetKind.HOLD, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
               math.nan)
    buf = encode_target(t)
    assert buf[1] == 2
    back = decode_target(buf)
    assert back.kind is TargetKind.HOLD
