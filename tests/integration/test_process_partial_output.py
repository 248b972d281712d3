"""Errors found mid-recording: exit 2, one line, and no run file left behind (issue 12.5).

Each recording is good for its first frames, so MediaPipe, Rerun and the run files are all
under way when the bad frame arrives: the staging directory must vanish with them.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfd_daemon.cli import main
from tests.integration.test_process_bad_input import _assert_one_line, _bundle

RUN_NAMES = ("trajectory.csv", "run.rrd", "landmarks.npz", "voice.jsonl", "summary.json")


def _process(capsys, source, out):
    rc = main(["process", "--source", source, "--voice", "none", "--out", str(out)])
    return rc, capsys.readouterr().err.strip().splitlines()


def _nothing_left(tmp_path, out):
    assert not out.exists(), sorted(p.name for p in out.iterdir())
    assert not list(tmp_path.glob(f".{out.name}.*")), "a staging directory survived"


@pytest.mark.parametrize(("row", "fragment"), [
    ("5,nan", "timestamps.csv:7: t = nan is not a finite time"),
    ("5,0.01", "timestamps.csv:7: t = 0.01 is not a finite time after"),
    ("5,1e300", "timestamps.csv:7: t = 1e300 is more than 1e+07 s after the first row's"),
])
def test_a_bad_timestamp_mid_recording_leaves_nothing(tmp_path, capsys, row, fragment):
    bundle = _bundle(tmp_path)
    rows = (bundle / "timestamps.csv").read_text().splitlines()
    rows[6] = row  # the 6th frame: five have gone through the whole session by then
    (bundle / "timestamps.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "o"
    rc, err = _process(capsys, str(bundle), out)
    _assert_one_line(rc, err, fragment)
    _nothing_left(tmp_path, out)


def _images(tmp_path, bad: str):
    root = tmp_path / "imgs"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    for i in range(8):
        h, w = (200, 320) if bad == "frame" and i == 5 else (240, 424)
        cv2.imwrite(str(root / "rgb" / f"{i:03d}.png"), np.full((h, w, 3), 20 * i, np.uint8))
        dh, dw = (120, 212) if bad == "depth" and i == 5 else (240, 424)
        cv2.imwrite(str(root / "depth" / f"{i:03d}.png"), np.full((dh, dw), 600, np.uint16))
    return root


@pytest.mark.parametrize(("bad", "fragment"), [
    ("frame", "rgb/005.png: size differs from the first image"),
    ("depth", "depth/005.png: not a 16-bit depth image of size 424x240"),
])
def test_a_wrong_size_image_mid_recording_leaves_nothing(tmp_path, capsys, bad, fragment):
    out = tmp_path / "o"
    rc, err = _process(capsys, f"images:{_images(tmp_path, bad)}", out)
    _assert_one_line(rc, err, fragment)
    _nothing_left(tmp_path, out)


def test_a_failed_run_keeps_the_previous_run_of_its_directory(tmp_path, capsys):
    out = tmp_path / "o"
    rc, _ = _process(capsys, f"images:{_images(tmp_path / 'good', 'none')}", out)
    assert rc == 0
    before = {n: (out / n).read_bytes() for n in RUN_NAMES}
    rc, err = _process(capsys, f"images:{_images(tmp_path, 'depth')}", out)
    _assert_one_line(rc, err, "depth/005.png")
    assert {n: (out / n).read_bytes() for n in RUN_NAMES} == before
    assert not list(tmp_path.glob(".o.*"))
