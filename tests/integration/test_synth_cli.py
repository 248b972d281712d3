"""`lfd-daemon synth`: bad photos exit 2 with one line; outputs are seeded and reproducible;
the bundle and the `.db3` of one run hold the same recording and its sidecars."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.sources import open_source
from lfd_daemon.synth.truth import load_truth

CAM = load_config(None).camera
PHOTO = "11k_f_palmar_open.jpg"


def _one_line_error(capsys, rc: int, *words: str) -> str:
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("lfd-daemon: error: "), err
    for w in words:
        assert w in err, err
    return err


def test_unreadable_photo_exits_2(tmp_path, capsys):
    bad = tmp_path / "hand.jpg"
    bad.write_bytes(b"this is not a JPEG")
    rc = main(["synth", "--photo", str(bad), "--out", str(tmp_path / "b")])
    _one_line_error(capsys, rc, "cannot read photo")
    assert not (tmp_path / "b" / "meta.json").exists()


def test_photo_without_a_hand_exits_2(tmp_path, capsys):
    rng = np.random.default_rng(0)
    img = np.full((480, 640, 3), 235, np.uint8)  # a plain wall with a few boxes, no hand
    for _ in range(5):
        x, y = rng.integers(0, 560), rng.integers(0, 400)
        img[y:y + 80, x:x + 80] = rng.integers(0, 255, 3)
    path = tmp_path / "wall.png"
    cv2.imwrite(str(path), img)
    rc = main(["synth", "--photo", str(path), "--out", str(tmp_path / "b.db3")])
    _one_line_error(capsys, rc, "no hand found")
    assert not (tmp_path / "b.db3").exists()


def test_missing_photo_and_bad_options_exit_2(shared, tmp_path, capsys):
    rc = main(["synth", "--photo", str(tmp_path / "none.jpg"), "--out", str(tmp_path / "b")])
    _one_line_error(capsys, rc, "no such file")
    photo = str(shared / "photos" / PHOTO)
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"), "--size", "big"])
    _one_line_error(capsys, rc, "--size")
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "a.db3"),
               "--out", str(tmp_path / "b.db3")])
    _one_line_error(capsys, rc, "at most one")
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"), "--distance", "-1"])
    _one_line_error(capsys, rc, "--distance")
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"), "--pinch", "--path", "s"])
    _one_line_error(capsys, rc, "--pinch", "pick-place")


def _depth_frames(bundle) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(bundle / "depth.mkv"), cv2.CAP_FFMPEG, [cv2.CAP_PROP_CONVERT_RGB, 0])
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            return out
        out.append(f)


@pytest.fixture(scope="module")
def made(shared, tmp_path_factory):
    """The same seed twice (the first as bundle + .db3 from one rendering), another seed."""
    root = tmp_path_factory.mktemp("synth_cli")
    photo = str(shared / "photos" / PHOTO)
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        db3 = ["--out", str(root / f"{name}.db3")] if name == "a" else []
        assert main(["synth", "--photo", photo, "--out", str(root / name), *db3,
                     "--seed", str(seed), "--duration", "1.5"]) == 0
    return root


def test_same_seed_same_recording_other_seed_another(made):
    a, b, c = made / "a", made / "b", made / "c"
    for name in ("truth.json", "audio.wav", "transcript.csv", "timestamps.csv",
                 "depth_crc32.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "truth.json").read_bytes() == (made / "a.truth.json").read_bytes()
    da, db, dc = _depth_frames(a), _depth_frames(b), _depth_frames(c)
    assert len(da) == len(db) == 23
    assert all(np.array_equal(x, y) for x, y in zip(da, db, strict=True))
    assert not np.array_equal(da[5], dc[5])
    assert (a / "truth.json").read_bytes() != (c / "truth.json").read_bytes()
    ma, mb = (json.loads((p / "meta.json").read_text()) for p in (a, b))
    ma.pop("created"), mb.pop("created")
    assert ma == mb and ma["synthetic"] is True and ma["seed"] == 7


def test_bundle_and_db3_hold_the_same_recording(made):
    truth = load_truth(made / "a")
    with open_source(str(made / "a.db3"), CAM, max_depth_m=10.0) as rs, \
            open_source(str(made / "a"), CAM, max_depth_m=10.0) as bundle:
        assert rs.intrinsics == bundle.intrinsics == truth.intrinsics
        assert rs.truth_path == made / "a.truth.json"
        assert rs.audio_path == made / "a.wav"
        assert rs.transcript_path == made / "a.transcript.csv"
        assert bundle.truth_path == made / "a" / "truth.json"
        assert bundle.audio_offset_s == pytest.approx(truth.audio_offset_s)
        pairs = list(zip(rs, bundle, strict=True))
    assert len(pairs) == len(truth.t) == 23
    for f, g in pairs:
        assert f.t == pytest.approx(g.t, abs=1e-6)
        assert f.t == pytest.approx(truth.t[f.index], abs=1e-5)
        assert np.array_equal(f.depth, g.depth), "depth is lossless in both"
        assert np.abs(f.color.astype(int) - g.color).mean() < 4, "mp4 is lossy, close"


def test_truth_records_hand_size_intrinsics_and_the_tip_projection(made):
    truth = load_truth(made / "a")
    d = json.loads((made / "a" / "truth.json").read_text())
    assert d["hand_size_m"] == pytest.approx(load_config(None).tracking.hand_size_m)
    assert d["photo"]["file"] == PHOTO and d["photo"]["landmarks"] == "annotations.json"
    k = truth.intrinsics
    assert (k.width, k.height) == (424, 240)
    p = truth.tip_xyz
    proj = np.column_stack([k.fx * p[:, 0] / p[:, 2] + k.cx, k.fy * p[:, 1] / p[:, 2] + k.cy])
    assert np.abs(proj - truth.tip_px).max() < 0.01
    wrist_mcp = np.linalg.norm(truth.landmarks_xyz[:, 9] - truth.landmarks_xyz[:, 0], axis=1)
    assert wrist_mcp == pytest.approx(truth.hand_size_m, rel=0.05)  # the drawn hand's size


def test_sizes_beyond_the_settings_ranges_and_unwritable_outputs_exit_2(shared, tmp_path,
                                                                         capsys):
    """Each was a traceback: --size 100000x100000 (a 30 GB frame), an --out it cannot create
    (sysfs refuses like a read-only file system, also for root)."""
    photo = str(shared / "photos" / PHOTO)
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"),
               "--size", "100000x100000"])
    _one_line_error(capsys, rc, "--size width = 100000: must be in [16, 4096]")
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"), "--cycles", "1000000"])
    _one_line_error(capsys, rc, "--cycles = 1000000: must be in [1, 100]")
    rc = main(["synth", "--photo", photo, "--out", str(tmp_path / "b"), "--hand-size", "5"])
    _one_line_error(capsys, rc, "--hand-size = 5.0: must be in [0.03, 0.3]")
    assert not (tmp_path / "b").exists()
    rc = main(["synth", "--photo", photo, "--out", "/sys/lfd-daemon-synth-test",
               "--duration", "0.2"])
    _one_line_error(capsys, rc, "cannot write /sys/lfd-daemon-synth-test")
