"""A .rrd file cut short is told from a whole one by its framing (Rerun's file sink only
prints its write errors). Files written by the real SDK, then cut, joined and damaged."""

from __future__ import annotations

import numpy as np
import pytest
import rerun as rr

from lfd_daemon.logging_rerun.logger import finish_recording, open_recording
from lfd_daemon.logging_rerun.rrdfile import (
    MESSAGE_HEADER,
    STREAM_HEADER_BYTES,
    check_whole,
    cut_at,
    seal,
)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rec = open_recording(path, kind="execute")
    rng = np.random.default_rng(0)
    for i in range(40):
        rec.set_time("time", duration=0.1 * i)
        rec.log("world/points", rr.Points3D(rng.random((300, 3))))
    finish_recording(rec, path)  # the end message is written here, not at collection
    return path.read_bytes()


def _message_ends(data: bytes) -> list[int]:
    pos, ends = STREAM_HEADER_BYTES, []
    while pos < len(data):
        _, n = MESSAGE_HEADER.unpack_from(data, pos)
        pos += MESSAGE_HEADER.size + n
        ends.append(pos)
    return ends


def test_a_file_the_sdk_closed_is_whole_and_every_cut_is_found(whole, tmp_path):
    p = tmp_path / "x.rrd"
    p.write_bytes(whole)
    assert cut_at(p) is None
    check_whole(p)
    ends = _message_ends(whole)
    assert ends[-1] == len(whole) and len(ends) > 5
    cuts = sorted({1, 4, STREAM_HEADER_BYTES, STREAM_HEADER_BYTES + 7, *ends[:-1],
                   *(e - 1 for e in ends), len(whole) - MESSAGE_HEADER.size} - {len(whole)})
    for n in cuts:  # mid-header, mid-message, at a message boundary, the end message gone
        p.write_bytes(whole[:n])
        at = cut_at(p)
        assert at is not None and at <= n, n
        with pytest.raises(OSError) as e:
            check_whole(p)
        assert e.value.filename == str(p) and "byte" in e.value.strerror


def test_streams_back_to_back_are_whole_and_damage_or_emptiness_is_not(whole, tmp_path):
    p = tmp_path / "x.rrd"
    p.write_bytes(whole + whole)
    assert cut_at(p) is None
    p.write_bytes(whole + whole[:100])
    assert len(whole) <= cut_at(p) < len(whole) + 100
    p.write_bytes(b"")
    assert cut_at(p) == 0
    p.write_bytes(b"RRF1" + whole[4:])
    assert cut_at(p) == 0


def test_a_file_too_large_to_walk_in_time_is_left_with_a_warning(whole, tmp_path, monkeypatch,
                                                                   caplog):
    from lfd_daemon.logging_rerun import rrdfile

    p = tmp_path / "x.rrd"
    p.write_bytes(whole * 300)  # 300 streams of ~14 messages
    monkeypatch.setattr(rrdfile, "WALK_BUDGET_S", 0.0)
    with pytest.raises(TimeoutError):
        cut_at(p)
    check_whole(p)  # no error: not known
    assert "not checked whole" in caplog.text


def test_a_file_that_stops_growing_is_found_after_its_stall_time():
    from lfd_daemon.logging_rerun.rrdfile import GrowthWatch

    w = GrowthWatch(10.0)
    sizes = [0, 0, 100, 100, 100, 5000]  # a pause shorter than the stall time is no stall
    assert not any(w.stalled(t, s) for t, s in zip([0, 5, 6, 9, 15.9, 16], sizes, strict=True))
    assert not w.stalled(25.9, 5000)
    assert w.stalled(26.0, 5000) and w.stalled(30.0, 5000)
    assert not w.stalled(30.5, 5001)  # grew again


def _rows(path) -> int:
    try:
        rec = rr.dataframe.load_recording(str(path))
    except ValueError:  # no recording in it yet
        return 0
    return rec.view(index="time", contents="world/points").select().read_all().num_rows


def test_seal_ends_a_cut_file_and_keeps_everything_rerun_could_read(whole, tmp_path):
    """A killed writer's file: cut back to its last whole message and ended. Rerun reads the
    same rows from it as from the cut file, and it is whole by the same check."""
    p = tmp_path / "x.rrd"
    ends, seen = _message_ends(whole), []
    for n in (STREAM_HEADER_BYTES + 7, ends[len(ends) // 2] + 5, ends[-2], len(whole) - 3):
        p.write_bytes(whole[:n])
        before = _rows(p)
        dropped = seal(p)
        assert cut_at(p) is None and dropped == n + MESSAGE_HEADER.size - p.stat().st_size
        assert _rows(p) == before, n
        seen.append(before)
    assert seen == sorted(seen) and seen[0] == 0  # Rerun reads a cut file up to the cut
    assert before == 40  # only the end message was missing: every row is there
    p.write_bytes(whole)
    assert seal(p) is None and p.read_bytes() == whole  # a whole file is left alone
    p.write_bytes(b"not a rerun file at all")
    with pytest.raises(ValueError, match="not a Rerun file"):
        seal(p)
    assert p.read_bytes() == b"not a rerun file at all"
