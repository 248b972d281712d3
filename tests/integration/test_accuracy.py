"""Tracking accuracy against synthetic ground truth (issue 3, "What must be shown").

Several open-hand photos, seeds and distances 0.45-0.85 m, each made by `lfd-daemon synth`
(30 fps, 424×240) and read back through the `.db3` path (librealsense's player) by
`lfd-daemon process`; the same recordings' colour video through the video path with the
right intrinsics and the person's hand photo (`[tracking] hand_photo`: the photo the hand
was cut from, or a webcam close-up made from it), and with the hand size alone.
The error is ‖filtered index tip (trajectory.csv) − truth tip‖ per frame.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT
from lfd_daemon.session.runfiles import read_trajectory
from lfd_daemon.synth.truth import load_truth

CASES = (  # (photo, seed, distance m): every open-hand photo, the distance range end to end
    ("11k_f_dorsal_open.jpg", 1, 0.45),
    ("11k_f_palmar_open.jpg", 2, 0.55),
    ("11k_m_dorsal_open.jpg", 3, 0.65),
    ("11k_m_palmar_open.jpg", 4, 0.75),
    ("11k_f_dorsal_open.jpg", 5, 0.85),
)
FPS = 30
DEMO = REPO_ROOT / "recordings" / "synth_demo"
# the first test pays for the session's recordings (~280 s on a quiet 2-core machine: close to
# the suite's 300 s per test); the tests themselves take seconds
pytestmark = pytest.mark.timeout(900)


def _errors(run: Path, truth) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame tip error (m; NaN where not valid) and the valid flags."""
    traj = read_trajectory(run / "trajectory.csv")
    assert len(traj) == len(truth.t), "one trajectory row per colour frame"
    assert np.allclose(traj[:, 0], truth.t, atol=1e-3), "frame times on the recording's clock"
    return np.linalg.norm(traj[:, 1:4] - truth.tip_xyz, axis=1), traj[:, 7] == 1


@pytest.fixture(scope="module")
def runs(shared, tmp_path_factory):
    """Synthesize each case (bundle and .db3 from one rendering), process both paths."""
    out = []
    for photo, seed, dist in CASES:
        d = tmp_path_factory.mktemp(f"acc{seed}")
        db3, bundle = d / "rec.db3", d / "bundle"
        assert main(["synth", "--photo", str(shared / "photos" / photo), "--out", str(db3),
                     "--out", str(bundle), "--seed", str(seed), "--distance", str(dist),
                     "--fps", str(FPS), "--no-audio"]) == 0
        truth = load_truth(db3)
        assert truth.hand_size_m == pytest.approx(0.085) and truth.fps == FPS
        assert main(["process", "--source", str(db3), "--out", str(d / "depth")]) == 0
        k = truth.intrinsics
        video = ["process", "--source", str(bundle / "color.mp4"), "--intrinsics",
                 f"{k.fx},{k.fy},{k.cx},{k.cy}"]
        assert main([*video, "--out", str(d / "video")]) == 0
        closeup = _webcam_closeup(shared / "photos" / photo, d / "closeup.jpg", seed)
        for run, hand_photo in (("video_photo", shared / "photos" / photo),
                                ("video_closeup", closeup)):
            cfg = d / f"{run}.toml"
            cfg.write_text(f"[tracking]\nhand_photo = {str(hand_photo)!r}\n")
            assert main([*video, "--config", str(cfg), "--out", str(d / run)]) == 0
        # The same, with the hand size measured once from the depth run (no truth used).
        cfg = d / "hand.toml"
        cfg.write_text(f"[tracking]\nhand_size_m = {_hand_size_from_depth(d / 'depth', k)!r}\n")
        assert main([*video, "--config", str(cfg), "--out", str(d / "video_cal")]) == 0
        out.append((f"{photo[4:-9]}/s{seed}/{dist}m", truth, d / "depth", d / "video"))
    return out


def _webcam_closeup(photo: Path, out: Path, seed: int) -> Path:
    """The hand as a user's calibration shot would show it: upright within ±15°, on a
    640×480 frame (wrist → middle MCP some 150 px), sensor noise, JPEG."""
    rng = np.random.default_rng(seed)
    img = cv2.imread(str(photo))
    h, w = img.shape[:2]
    M = cv2.getRotationMatrix2D((w / 2, h / 2), 180 + rng.uniform(-15, 15), 0.4)
    M[:, 2] += (320 - w / 2, 240 - h / 2)
    shot = cv2.warpAffine(img, M, (640, 480), flags=cv2.INTER_AREA, borderValue=(235, 235, 235))
    shot = np.clip(shot + rng.normal(0, 3, shot.shape), 0, 255).astype(np.uint8)
    cv2.imwrite(str(out), shot, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return out


def _hand_size_from_depth(run: Path, k) -> float:
    """The hand size as MediaPipe sees it, measured where depth was read: the palm's depth
    times the wrist → middle-MCP span on the image (at unit depth)."""
    lm = np.load(run / "landmarks.npz")
    ok = lm["depth_source"] == "depth"
    px, xyz = lm["px"][ok], lm["xyz"][ok]
    span = np.hypot((px[:, 9, 0] - px[:, 0, 0]) / k.fx, (px[:, 9, 1] - px[:, 0, 1]) / k.fy)
    z_palm = np.nanmedian(xyz[:, [0, 5, 9, 13, 17], 2], axis=1)
    size = z_palm * span
    return float(np.median(size[np.isfinite(size)]))


def test_depth_path_median_p95_and_valid(runs, figures):
    pooled = []
    for name, truth, run, _ in runs:
        err, valid = _errors(run, truth)
        inview = truth.hand_visible
        e = err[inview & valid] * 1e3
        pooled.append(e)
        figures.record(f"{name} median", np.median(e), "mm", "<= 10")
        figures.record(f"{name} p95", np.percentile(e, 95), "mm", "<= 25")
        figures.record(f"{name} valid in view", valid[inview].mean() * 100, "%", ">= 97")
        assert np.median(e) <= 10
        assert np.percentile(e, 95) <= 25
        assert valid[inview].mean() >= 0.97
    allv = np.concatenate(pooled)
    figures.record("all recordings median", np.median(allv), "mm", "<= 10")
    figures.record("all recordings p95", np.percentile(allv, 95), "mm", "<= 25")


def _episode_max(runs, figures, flag: str, label: str, limit_mm: float) -> None:
    for name, truth, run, _ in runs:
        err, valid = _errors(run, truth)
        m = getattr(truth, flag)
        assert m.any(), f"{name}: no {label} episode"
        assert valid[m].all(), f"{name}: the track was lost during the {label} episode"
        worst = err[m].max() * 1e3
        figures.record(f"{name} {label} max", worst, "mm", f"<= {limit_mm:g}")
        assert worst <= limit_mm


def test_fingertip_depth_dropout_of_0_3_s(runs, figures):
    for _, truth, _, _ in runs:
        assert truth.dropout.sum() / truth.fps >= 0.3
    _episode_max(runs, figures, "dropout", "tip dropout", 20)


def test_no_hand_episode_of_0_15_s(runs, figures):
    for _, truth, _, _ in runs:
        assert truth.no_hand.sum() / truth.fps >= 0.15
    _episode_max(runs, figures, "no_hand", "no hand", 40)


def test_misregistered_depth(runs, figures):
    _episode_max(runs, figures, "misregistered", "misregistered", 25)


def test_during_a_dropout_the_tip_depth_comes_from_the_other_landmarks(runs):
    for name, truth, run, _ in runs:
        src = np.load(run / "landmarks.npz")["depth_source"]
        used = src[truth.dropout]
        assert (used == "other-landmarks").mean() >= 0.8, f"{name}: {list(used)}"


def _video_medians(runs, figures, run_name: str, label: str) -> list[np.ndarray]:
    pooled = []
    for name, truth, _, video_run in runs:
        err, valid = _errors(video_run.parent / run_name, truth)
        e = err[truth.hand_visible & valid] * 1e3
        pooled.append(e)
        figures.record(f"{name} video median{label}", np.median(e), "mm", "<= 40")
    figures.record(f"video path median{label}, all", np.median(np.concatenate(pooled)), "mm",
                   "<= 40")
    return pooled


@pytest.mark.parametrize(("run", "label"), [("video_photo", ", hand photo"),
                                           ("video_closeup", ", webcam close-up")])
def test_video_path_median(runs, figures, run, label):
    """Colour only, the right intrinsics and the person's hand: its size and a photo of it
    (the photo the hand was cut from, or a webcam close-up made from it)."""
    pooled = _video_medians(runs, figures, run, label)
    assert all(np.median(e) <= 40 for e in pooled)


@pytest.mark.xfail(strict=True, reason="not met: from the hand size alone the depth rests on "
                   "MediaPipe's tracked wrist, 0-13 % of the span off its static-mode wrist "
                   "per person (docs/DECISIONS.md, 'Video-path figure')")
def test_video_path_median_from_the_hand_size_alone(runs, figures):
    pooled = _video_medians(runs, figures, "video", ", size only")
    assert all(np.median(e) <= 40 for e in pooled)


def test_video_path_median_with_the_hand_size_measured_from_depth(runs, figures):
    """Another calibration than the hand photo (above): what a user gets after
    measuring their hand once with a depth camera (`_hand_size_from_depth`)."""
    for name, truth, depth_run, _ in runs:
        size = _hand_size_from_depth(depth_run, truth.intrinsics)
        figures.record(f"{name} measured hand size", size * 100, "cm",
                       f"drawn {truth.hand_size_m * 100:.1f}")
    pooled = _video_medians(runs, figures, "video_cal", ", measured size")
    assert all(np.median(e) <= 40 for e in pooled)


def test_demo_recording_processes_well_under_a_minute(tmp_path, figures):
    if not (DEMO / "meta.json").is_file():
        pytest.fail(f"the demo bundle {DEMO} is missing")
    t0 = time.monotonic()
    assert main(["process", "--source", str(DEMO), "--out", str(tmp_path / "run")]) == 0
    wall = time.monotonic() - t0
    truth = load_truth(DEMO)
    err, valid = _errors(tmp_path / "run", truth)
    e = err[truth.hand_visible & valid] * 1e3
    figures.record("demo process wall time", wall, "s", "< 30")
    figures.record("demo median", np.median(e), "mm", "<= 10")
    assert wall < 30
    assert np.median(e) <= 10
    size = sum(f.stat().st_size for f in DEMO.iterdir())
    figures.record("demo bundle size", size / 1e6, "MB", "<= 15")
    assert size <= 15e6
