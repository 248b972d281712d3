"""Bad input to `process`: exit status 2 and one line on stderr, never a traceback."""

from __future__ import annotations

import random
import shutil

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def _assert_one_line(rc, err, fragment):
    assert rc == 2
    assert len(err) == 1, err
    assert err[0].startswith("lfd-daemon: error: ")
    assert "Traceback" not in err[0]
    assert fragment.lower() in err[0].lower(), err[0]


def test_missing_path(tmp_path, capsys):
    rc, err = _run(capsys, ["process", "--source", str(tmp_path / "nope.mp4"),
                            "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "nope.mp4")


def test_file_that_is_not_a_video(tmp_path, capsys):
    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video\n" * 100)
    rc, err = _run(capsys, ["process", "--source", str(bad), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "notes.mp4")


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_corrupt_db3(tmp_path, capsys, damage):
    bad = tmp_path / "rec.db3"
    if damage == "garbage":
        bad.write_bytes(b"\x00\x01garbage" * 1000)
    else:
        data = _good_db3(tmp_path / "good.db3").read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    rc, err = _run(capsys, ["process", "--source", str(bad), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "rec.db3")


def test_bundle_with_broken_meta(tmp_path, capsys):
    bundle = _bundle(tmp_path)
    (bundle / "meta.json").write_text('{"format": "lfd-bundle", "fps": ')
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "meta.json")


def test_config_with_unknown_key(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[tracking]\npoint = 'index_tip'\nfingers = 5\n")
    rc, err = _run(capsys, ["process", "--source", "x.mp4", "--config", str(cfg),
                            "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "tracking.fingers")


def test_bad_intrinsics_argument(tmp_path, capsys):
    rc, err = _run(capsys, ["process", "--source", "x.mp4", "--intrinsics", "1,2",
                            "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "intrinsics")


def test_unknown_source_spec(tmp_path, capsys):
    rc, err = _run(capsys, ["process", "--source", "telescope:3", "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "telescope")


def test_missing_required_argument(capsys):
    rc, err = _run(capsys, ["process", "--source", "x.mp4"])
    _assert_one_line(rc, err, "--out")


@pytest.mark.parametrize("argv, fragment", [
    (["--fps", "-3"], "--fps"),
    (["--max-depth", "nan"], "--max-depth"),
    (["--intrinsics", "nan,500,320,240"], "intrinsics"),
])
def test_bad_numbers(tmp_path, capsys, argv, fragment):
    rc, err = _run(capsys, ["process", "--source", "x.mp4", *argv, "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, fragment)


def _bundle(tmp_path):
    from lfd_daemon.messages import Intrinsics
    from lfd_daemon.sources.bundle import BundleWriter

    bundle = tmp_path / "bundle"
    k = Intrinsics(300.0, 300.0, 212.0, 120.0, 424, 240)
    with BundleWriter(bundle, 15.0, k, generator="test") as w:
        for i in range(8):
            w.write(i / 15, np.full((240, 424, 3), 20 * i, np.uint8),
                    np.full((240, 424), 0.6, np.float32))
    return bundle


def test_bundle_with_bad_distortion(tmp_path, capsys):
    import json

    bundle = _bundle(tmp_path)
    meta = json.loads((bundle / "meta.json").read_text())
    meta["intrinsics"]["dist"] = "abc"
    (bundle / "meta.json").write_text(json.dumps(meta))
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "intrinsics.dist")


def test_bundle_with_a_nan_timestamp(tmp_path, capsys):
    bundle = _bundle(tmp_path)
    rows = (bundle / "timestamps.csv").read_text().splitlines()
    rows[4] = "3,nan"
    (bundle / "timestamps.csv").write_text("\n".join(rows) + "\n")
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "timestamps.csv:5")


def _good_db3(path):
    from lfd_daemon.messages import Intrinsics
    from lfd_daemon.sources.rs_writer import write_db3

    k = Intrinsics(300.0, 300.0, 212.0, 120.0, 424, 240)
    frames = [(i / 15, np.full((240, 424, 3), i * 10, np.uint8),
               np.full((240, 424), 0.5, np.float32)) for i in range(10)]
    write_db3(path, frames, k, 15.0)
    return path


def test_db3_with_a_topic_librealsense_does_not_expect(tmp_path, capsys, monkeypatch):
    """One letter of an option's topic changed: librealsense's load_device spun forever with
    the GIL held (found by seeded byte mutations of a recording: the process never ended)."""
    import sqlite3

    from lfd_daemon.sources import realsense

    monkeypatch.setattr(realsense, "_OPEN_S", 3.0)  # the child really hangs and is killed
    bad = _good_db3(tmp_path / "rec.db3")
    con = sqlite3.connect(bad)
    with con:
        n = con.execute("UPDATE topics SET name = replace(name, 'Frames_Queue', 'Frames_Jueue')"
                        ).rowcount
    con.close()
    assert n >= 1
    rc, err = _run(capsys, ["process", "--source", str(bad), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "rec.db3: librealsense did not open it in 3 s")
    assert not (tmp_path / "o").exists()


def test_db3_with_a_damaged_frame_says_how_many_played(tmp_path, caplog):
    """A colour message cut short ends librealsense's playback there: 5 of 10 frames came,
    without a word."""
    import logging
    import sqlite3

    from lfd_daemon.config import load_config
    from lfd_daemon.sources import open_source

    path = _good_db3(tmp_path / "rec.db3")
    con = sqlite3.connect(path)
    with con:
        (topic,) = con.execute("SELECT id FROM topics WHERE name LIKE '%Color_0/image/data%'"
                               ).fetchone()
        ids = [r[0] for r in con.execute("SELECT id FROM messages WHERE topic_id = ? "
                                         "ORDER BY timestamp", (topic,))]
        con.execute("UPDATE messages SET data = substr(data, 1, 60) WHERE id = ?", (ids[5],))
    con.close()
    with caplog.at_level(logging.WARNING, logger="lfd_daemon.sources.realsense"), \
            open_source(str(path), load_config().camera) as src:
        played = sum(1 for _ in src)
    assert played < len(ids)
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}: librealsense played {played} of its {len(ids)} colour frames (the others "
        f"are damaged?)"]


def test_bundle_with_truncated_depth(tmp_path, capsys):
    bundle = _bundle(tmp_path)
    data = (bundle / "depth.mkv").read_bytes()
    (bundle / "depth.mkv").write_bytes(data[: len(data) // 3])
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "depth.mkv")


def test_bundle_with_damaged_depth(tmp_path, capsys):
    """200 flipped bytes in depth.mkv decoded to other depths without an error: the tip
    error went from 3.8 to 341 mm and `process` exited 0. Each frame's CRC-32 finds it."""
    bundle = tmp_path / "demo"
    shutil.copytree(REPO_ROOT / "recordings" / "synth_demo", bundle)
    data = bytearray((bundle / "depth.mkv").read_bytes())
    rng = np.random.default_rng(1)
    for i in rng.integers(10_000, len(data), 200):
        data[i] ^= 0xFF
    (bundle / "depth.mkv").write_bytes(bytes(data))
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "does not match its checksum in depth_crc32.csv")
    assert not (tmp_path / "o").exists()


def test_bundle_with_damaged_colour(tmp_path, capsys):
    """200 flipped bytes in color.mp4: the decoder lost a frame, and every later colour frame
    would have been paired with the next one's time and depth (it processed 96 of 97, exit 0)."""
    bundle = tmp_path / "demo"
    shutil.copytree(REPO_ROOT / "recordings" / "synth_demo", bundle)
    data = bytearray((bundle / "color.mp4").read_bytes())
    rng = random.Random(1)
    for _ in range(200):
        data[rng.randrange(2000, len(data) - 2000)] ^= 0xFF
    (bundle / "color.mp4").write_bytes(bytes(data))
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    ours = [e for e in err if e.startswith("lfd-daemon")]  # and the session's warnings
    assert rc == 2 and len(ours) == 1 and "only 96 of its 97 frames decode" in ours[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, fragment", [
    (lambda rows: rows[:5], "depth_crc32.csv: 4 rows for 8 frames"),
    (lambda rows: [rows[0], "1,310b3eef", *rows[2:]], "depth_crc32.csv:2"),
    (lambda rows: ["index,crc"] + rows[1:], "header must be 'index,crc32'"),
])
def test_bundle_with_a_bad_checksum_file(tmp_path, capsys, edit, fragment):
    bundle = _bundle(tmp_path)
    path = bundle / "depth_crc32.csv"
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, fragment)


def test_a_reused_run_directory_keeps_nothing_stale(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "demos").mkdir(parents=True)
    (out / "skills.json").write_text("{}")
    (out / "demos" / "000.npz").write_bytes(b"")
    bundle = _bundle(tmp_path)  # flat colour: no hand, nothing learned
    rc, _ = _run(capsys, ["process", "--source", str(bundle), "--voice", "none",
                          "--out", str(out)])
    assert rc == 0
    assert not (out / "skills.json").exists() and not (out / "demos").exists()
    assert (out / "summary.json").is_file()


@pytest.mark.parametrize("photo", ["missing", "not_an_image", "no_hand"])
def test_bad_hand_photo(tmp_path, capsys, photo):
    import cv2

    path = tmp_path / f"{photo}.png"
    if photo == "not_an_image":
        path.write_text("not a png\n")
    elif photo == "no_hand":
        cv2.imwrite(str(path), np.full((480, 640, 3), 128, np.uint8))
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[tracking]\nhand_photo = {str(path)!r}\n")
    rc, err = _run(capsys, ["process", "--source", "x.mp4", "--config", str(cfg),
                            "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "hand_photo")
    assert photo != "no_hand" or "no hand found" in err[0]


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("fx", -300.0, "'intrinsics.fx' = -300.0 must be in (0, 100000]"),  # 147 mm off, silently
    ("fy", 0.0, "'intrinsics.fy' = 0.0 must be in (0, 100000]"),
    ("cx", 1e9, "'intrinsics.cx' = 1000000000.0 must be in [-424, 848]"),
])
def test_bundle_with_impossible_intrinsics(tmp_path, capsys, key, value, fragment):
    import json

    bundle = _bundle(tmp_path)
    meta = json.loads((bundle / "meta.json").read_text())
    meta["intrinsics"][key] = value
    (bundle / "meta.json").write_text(json.dumps(meta))
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, fragment)


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("version", True, "unsupported version True"),  # True == 1 was taken
    ("fps", 1e-320, "'fps' = 1e-320 must be in [1, 1000]"),  # `record` wrote a 0 fps .db3
    ("frames", 0.5, "'frames' must be a whole number, got 0.5"),  # taken, then ignored
    ("depth", None, "'depth' must be true or false, got None"),  # its depth video ignored
])
def test_bundle_with_meta_values_of_the_wrong_kind(tmp_path, capsys, key, value, fragment):
    import json

    bundle = _bundle(tmp_path)
    meta = json.loads((bundle / "meta.json").read_text())
    meta[key] = value
    (bundle / "meta.json").write_text(json.dumps(meta))
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, fragment)


def test_bundle_with_fewer_timestamps_than_frames(tmp_path, capsys):
    """It processed the first rows' frames and exited 0 (30 rows for 97 frames)."""
    bundle = _bundle(tmp_path)
    rows = (bundle / "timestamps.csv").read_text().splitlines()
    (bundle / "timestamps.csv").write_text("\n".join(rows[:4]) + "\n")
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, f"timestamps.csv: 3 rows for {len(rows) - 1} frames")


def test_a_huge_image_is_refused_from_its_header(tmp_path, capsys):
    """16000×12000 decoded to ~0.6 GB (2 GB in the process); the header says so first: the
    file here is only the PNG signature and IHDR of such an image, nothing to decode."""
    import struct
    import zlib

    (tmp_path / "imgs" / "rgb").mkdir(parents=True)
    ihdr = struct.pack(">IIBBBBB", 16000, 12000, 8, 2, 0, 0, 0)
    png = (b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + ihdr
           + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr)))
    (tmp_path / "imgs" / "rgb" / "000.png").write_bytes(png)
    rc, err = _run(capsys, ["process", "--source", f"images:{tmp_path / 'imgs'}",
                            "--out", str(tmp_path / "o")])
    _assert_one_line(rc, err, "000.png: 16000x12000 px is beyond the 8192 px a side")


def test_out_that_is_the_recording_itself(tmp_path, capsys):
    """It mixed the run files into the recording's directory, exit 0."""
    bundle = _bundle(tmp_path)
    before = sorted(p.name for p in bundle.iterdir())
    rc, err = _run(capsys, ["process", "--source", str(bundle), "--out", f"{bundle}/"])
    _assert_one_line(rc, err, "is the recording itself")
    assert sorted(p.name for p in bundle.iterdir()) == before
