"""Frame sources read back what was written: RealSense `.db3` through librealsense's own
recorder and player, bundles, image folders, video files and the webcam path."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lfd_daemon.config import load_config
from lfd_daemon.errors import DeviceError, InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.sources import open_source
from lfd_daemon.sources.bundle import BundleWriter
from lfd_daemon.sources.rs_writer import write_db3

CAM = load_config(None).camera
K = Intrinsics(300.0, 301.0, 211.5, 119.5, 424, 240)
FPS = 15.0


def _frames(n: int, seed: int = 0, jitter: bool = False):
    """Distinct noisy frames with a per-frame depth; irregular timestamps when `jitter`."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS + (rng.uniform(-0.01, 0.01, n) if jitter else 0.0)
    t[0] = 0.0
    for i in range(n):
        bgr = rng.integers(0, 255, (K.height, K.width, 3), dtype=np.uint8)
        depth = np.full((K.height, K.width), 0.4 + 0.01 * i, np.float32)
        depth[: 10 * (i % 5)] = 0.0  # holes
        yield float(t[i]), bgr, depth


@pytest.fixture(scope="module")
def db3(tmp_path_factory):
    path = tmp_path_factory.mktemp("rs") / "rec.db3"
    n = write_db3(path, _frames(40, jitter=True), K, FPS)
    assert n == 40
    return path


def test_db3_every_colour_frame_once_with_depth(db3, figures):
    expected = list(_frames(40, jitter=True))
    with open_source(str(db3), CAM, max_depth_m=2.0) as src:
        assert src.kind == "realsense-recording" and src.has_depth and src.n_frames == 40
        assert src.intrinsics == K
        got = []
        for f in src:
            time.sleep(0.02)  # a consumer slower than playback must not lose frames
            got.append(f)
    assert [f.index for f in got] == list(range(40))
    for f, (t, bgr, depth) in zip(got, expected, strict=True):
        assert f.t == pytest.approx(t, abs=1e-6)
        assert f.color_order == "bgr" and np.array_equal(f.color, bgr)
        assert f.depth is not None and f.depth.dtype == np.float32
        assert np.allclose(f.depth, depth, atol=0.0005)
        assert f.intrinsics == K
    figures.record("db3 frames back", len(got), "of 40")


def test_db3_depth_clipped_at_max_depth(db3):
    with open_source(str(db3), CAM, max_depth_m=0.605) as src:
        depths = np.array([float(f.depth.max()) for f in src])
    true = 0.4 + 0.01 * np.arange(40)
    assert np.allclose(depths, np.where(true <= 0.605, true, 0.0), atol=0.0005)


def test_db3_paced_to_real_time(db3):
    t0 = time.monotonic()
    with open_source(str(db3), CAM, realtime=True) as src:
        n = sum(1 for _ in src)
    assert n == 40
    assert time.monotonic() - t0 >= 39 / FPS - 0.1


def test_bundle_round_trip_streams_lossless_depth(tmp_path):
    frames = list(_frames(12, seed=3, jitter=True))
    with BundleWriter(tmp_path / "b", FPS, K, generator="test") as w:
        for t, bgr, depth in frames:
            w.write(t, bgr, depth)
    (tmp_path / "b" / "audio.wav").write_bytes(b"")
    with open_source(str(tmp_path / "b"), CAM, max_depth_m=5.0) as src:
        assert src.kind == "bundle" and src.n_frames == 12 and src.intrinsics == K
        assert src.audio_path == tmp_path / "b" / "audio.wav" and src.truth_path is None
        got = list(src)
    assert len(got) == 12
    for f, (t, _, depth) in zip(got, frames, strict=True):
        assert f.t == pytest.approx(t, abs=1e-9)
        assert np.array_equal(np.rint(f.depth * 1000), np.rint(depth * 1000))  # FFV1, lossless


def test_a_bundle_whose_video_lost_frames_is_an_error_naming_it(tmp_path):
    """OpenCV's writer drops frames it cannot write (a full disk) silently: `close` counts the
    frames in the file and refuses the bundle."""
    w = BundleWriter(tmp_path / "b", FPS, K, generator="test")
    real = w.color

    class Losing:  # the real writer, but every third frame lost as on a full disk
        def __init__(self) -> None:
            self.i = 0

        def write(self, img: np.ndarray) -> None:
            self.i += 1
            if self.i % 3:
                real.write(img)

        def release(self) -> None:
            real.release()

    w.color = Losing()
    for t, bgr, depth in _frames(9, seed=4):
        w.write(t, bgr, depth)
    with pytest.raises(OSError, match=r"kept 6 of 9 frames") as e:
        w.close()
    assert e.value.filename == str(tmp_path / "b" / "color.mp4")
    assert not (tmp_path / "b" / "meta.json").exists()  # never a bundle that reads as whole


def test_images_folder_real_rgbd(shared):
    root = shared / "rgbd" / "hrt1_task_1"
    intr = Intrinsics(554.25, 554.25, 320.5, 240.5, 0, 0)
    with open_source(f"images:{root}", CAM, intrinsics=intr, fps=10.0, max_depth_m=1.6) as src:
        assert src.has_depth and src.n_frames == 40
        frames = list(src)
    assert len(frames) == 40 and frames[1].t == pytest.approx(0.1)
    f = frames[0]
    assert f.intrinsics == Intrinsics(554.25, 554.25, 320.5, 240.5, 640, 480)
    assert f.depth.shape == (480, 640) and 0 < f.depth.max() <= 1.6
    assert 0.02 < (f.depth == 0).mean() < 0.9


def test_video_file_monocular_with_fov(shared):
    path = shared / "videos" / "mps_hand_landmarker_test_video.mp4"
    with open_source(str(path), CAM) as src:
        assert not src.has_depth and src.n_frames == 202
        k = src.intrinsics
        frames = [f for _, f in zip(range(30), src, strict=False)]
    assert (k.width, k.height) == (640, 360)
    assert k.fx == pytest.approx(0.5 * 640 / np.tan(np.radians(CAM.hfov_deg) / 2))
    assert frames[25].t == pytest.approx(1.0) and frames[0].depth is None


def test_webcam_path_stamped_at_grab(shared):
    from lfd_daemon.sources.video import WebcamSource

    path = shared / "videos" / "mps_hand_landmarker_test_video.mp4"
    t_before = time.monotonic()
    with WebcamSource(str(path), CAM, None) as cam:
        ts = [f.t for _, f in zip(range(10), cam, strict=False)]
    assert len(ts) == 10 and ts[0] >= t_before and np.all(np.diff(ts) > 0)
    assert ts[-1] <= time.monotonic()


def test_no_realsense_camera_is_a_clear_device_error():
    with pytest.raises(DeviceError, match="realsense"):
        open_source("realsense", CAM)


@pytest.mark.parametrize("spec, fragment", [
    ("images:/nonexistent/dir", "no such directory"),
    ("webcam:front", "webcam index"),
    ("/nonexistent/rec.bag", "no such file"),
])
def test_bad_specs(spec, fragment):
    with pytest.raises(InputError, match=fragment):
        open_source(spec, CAM)


def test_bag_with_bad_header(tmp_path):
    bad = tmp_path / "x.bag"
    bad.write_bytes(b"not a bag at all")
    with pytest.raises(InputError, match="not a ROS bag"):
        open_source(str(bad), CAM)


def test_db3_sidecars_carry_audio_clock(db3, tmp_path):
    import shutil

    rec = tmp_path / "rec.db3"
    shutil.copy(db3, rec)
    (tmp_path / "rec.wav").write_bytes(b"")
    (tmp_path / "rec.meta.json").write_text(
        '{"format": "lfd-db3-sidecar", "version": 1, "audio_offset_s": -0.25}')
    with open_source(str(rec), CAM) as src:
        assert src.audio_path == tmp_path / "rec.wav" and src.audio_offset_s == -0.25
    (tmp_path / "rec.meta.json").write_text('{"format": "lfd-db3-sidecar", "audio_offset_s": "x"}')
    with pytest.raises(InputError, match="rec.meta.json"):
        open_source(str(rec), CAM)
