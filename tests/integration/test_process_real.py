"""`lfd-daemon process` on real imagery: the shared clips and RGB-D demonstrations."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER, read_trajectory

VIDEOS = [
    "mps_hand_landmarker_test_video.mp4",
    "mps_gesture_recognizer_test_video.mp4",
    "slp_pose_test_video.mp4",
    "dexretargeting_human_hand_video.mp4",
]
RGBD = ["hrt1_task_1", "hrt1_task_2", "hrt1_task_3"]  # processed once in conftest.rgbd_runs


def _check_run_files(out: Path, n_frames: int) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    traj = read_trajectory(out / "trajectory.csv")
    assert (out / "trajectory.csv").read_text().splitlines()[0] == TRAJECTORY_HEADER
    assert len(traj) == n_frames == summary["frames"]
    assert np.all(np.diff(traj[:, 0]) > 0), "one row per colour frame, in time order"
    valid = traj[:, 7] == 1
    assert np.isfinite(traj[valid, 1:7]).all() and np.isnan(traj[~valid, 1:7]).all()
    lm = np.load(out / "landmarks.npz")
    assert lm["xyz"].shape == (n_frames, 21, 3) and lm["px"].shape == (n_frames, 21, 2)
    assert set(lm["depth_source"]) <= {"depth", "other-landmarks", "monocular", "none"}
    assert np.isnan(lm["xyz"][~lm["detected"]]).all()
    assert summary["valid_rate"] == pytest.approx(valid.mean())
    assert (out / "run.rrd").stat().st_size > 0
    return summary


@pytest.mark.parametrize("name", VIDEOS)
def test_real_video_runs_through(shared, tmp_path, name, figures):
    path = shared / "videos" / name
    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    out = tmp_path / "run"
    assert main(["process", "--source", str(path), "--out", str(out)]) == 0
    s = _check_run_files(out, n)
    figures.record(f"{name[:24]} detection", s["detection_rate"] * 100, "%")
    figures.record(f"{name[:24]} valid", s["valid_rate"] * 100, "%")
    assert s["depth_sources"]["depth"] == 0  # colour only: monocular
    assert s["detection_rate"] > 0.25  # the blurred wave is found in about a third


@pytest.mark.parametrize("task", RGBD)
def test_real_rgbd_tip_never_jumps_to_background(shared, rgbd_runs, task, figures):
    out = rgbd_runs[task]
    n = len(list((shared / "rgbd" / task / "rgb").glob("*.jpg")))
    s = _check_run_files(out, n)
    traj = read_trajectory(out / "trajectory.csv")
    z = traj[traj[:, 7] == 1, 3]
    figures.record(f"{task} detection", s["detection_rate"] * 100, "%")
    figures.record(f"{task} valid", s["valid_rate"] * 100, "%")
    figures.record(f"{task} max tip depth", z.max(), "m", "<= 1.5")
    assert s["depth_sources"]["depth"] > 0.5 * n
    assert z.max() <= 1.5, "a filtered tip point landed on the background"
    assert s["valid_rate"] > 0.8


def test_rrd_reads_back_with_design_entity_paths(rgbd_runs):
    import rerun.dataframe as rdf

    rec = rdf.load_recording(str(rgbd_runs["hrt1_task_1"] / "run.rrd"))
    paths = {c.entity_path for c in rec.schema().component_columns()}
    for p in ["/world/camera", "/world/camera/image", "/world/camera/image/color",
              "/world/camera/image/depth", "/world/camera/image/landmarks2d",
              "/world/camera/hand/landmarks3d", "/world/camera/hand/tip/raw",
              "/world/camera/hand/tip/filtered", "/hand/speed"]:
        assert p in paths, p
    view = rec.view(index="frame", contents="/world/camera/hand/tip/filtered")
    table = view.select().read_all()
    assert table.num_rows > 20
