"""MediaPipe Pose beside Hands on the real clips: one pass of each tracker per clip."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

from lfd_daemon.config import CameraConfig, TrackingConfig, load_config
from lfd_daemon.errors import InputError
from lfd_daemon.perception.body import HAND_POINTS
from lfd_daemon.perception.hands import HandDetector
from lfd_daemon.perception.landmarks import WRIST
from lfd_daemon.perception.pose import PoseDetector, open_detector
from lfd_daemon.session.track import HandTrack
from lfd_daemon.sources.video import VideoFileSource

# clip: (Pose's rate of the right hand at least, Hands' rate as measured before Pose)
CLIPS = {"slp_pose_test_video.mp4": 0.55, "mps_gesture_recognizer_test_video.mp4": 0.70}
POSE = TrackingConfig(model="pose", point="palm", hand="right")


@dataclass
class Pass:
    frames: int
    pose_found: np.ndarray  # (N,) the right hand's palm from Pose
    hands_found: np.ndarray  # (N,) any hand from Hands
    pose_wrist_px: np.ndarray  # (N, 2) Pose's right wrist, NaN where not seen
    pose_left_wrist_px: np.ndarray  # (N, 2) and its left wrist in the same frames
    hands_labels_at_pose_wrist: list[int]  # Hands' label of the hand nearest Pose's wrist
    palm_z_m: np.ndarray  # (N,) colour-only depth of the tracked palm (Kalman, NaN: no track)


@pytest.fixture(scope="session")
def passes(shared) -> dict[str, Pass]:
    out = {}
    for name in CLIPS:
        src = VideoFileSource(shared / "videos" / name, CameraConfig(), None, None)
        track = HandTrack(dataclasses.replace(load_config(), tracking=POSE))
        pf, hf, wrist, left, labels, z = [], [], [], [], [], []
        with PoseDetector(POSE) as pose, HandDetector(TrackingConfig()) as hands:
            for i, fr in enumerate(src.frames()):
                rgb = fr.rgb()
                ph, hh = pose.detect(rgb), hands.detect(rgb)
                pf.append(bool(ph))
                hf.append(bool(hh))
                wrist.append(ph[0].px[WRIST] if ph else np.full(2, np.nan))
                left.append(ph[0].body.px[HAND_POINTS["left"][0]] if ph else np.full(2, np.nan))
                if ph and hh:
                    d = [np.linalg.norm(h.px[WRIST] - ph[0].px[WRIST]) for h in hh]
                    labels.append(hh[int(np.argmin(d))].handedness)
                _, state = track.step(i, fr.t, ph, None, fr.intrinsics)
                z.append(float(state.pos[2]) if state.valid else np.nan)
        src.close()
        out[name] = Pass(len(pf), np.array(pf), np.array(hf), np.array(wrist), np.array(left),
                         labels, np.array(z))
    return out


@pytest.mark.parametrize("name", list(CLIPS))
def test_pose_finds_the_right_hand_more_often_where_the_arm_is_far(passes, name, figures):
    p = passes[name]
    assert p.frames > 50
    pose, hands = p.pose_found.mean(), p.hands_found.mean()
    figures.record(f"{name} pose right hand", 100 * pose, "%", f">= {100 * CLIPS[name]:.0f}")
    figures.record(f"{name} hands any hand", 100 * hands, "%")
    assert pose >= CLIPS[name]


def test_pose_right_is_the_hand_hands_labels_left(passes, figures):
    """The sides' convention (body.py): Pose's right wrist on an unmirrored image is the hand
    that Hands, which assumes a mirrored image, labels "Left" (0)."""
    labels = np.concatenate([passes[n].hands_labels_at_pose_wrist for n in CLIPS])
    assert len(labels) > 100
    share = float(np.mean(labels == 0))
    figures.record("pose right = hands 'Left'", 100 * share, "%", ">= 95")
    assert share >= 0.95


def test_colour_only_palm_depth_from_the_body_is_plausible_and_steady(passes, figures):
    """The pose hand through the tracking stage (observation, 21-landmark Kalman, tracked
    palm). No depth truth for these clips (a phone selfie, a webcam): the palm must lie where
    a hand before such a camera can (0.1-4 m: closer, it would fill the image), and move
    between frames no faster than a hand does (3 m/s at 25 fps)."""
    for name in CLIPS:
        z = passes[name].palm_z_m
        seen = np.isfinite(z)
        figures.record(f"{name} palm tracked", 100 * seen.mean(), "%")
        assert seen.mean() >= passes[name].pose_found.mean() - 0.05
        figures.record(f"{name} palm depth median", float(np.median(z[seen])), "m")
        assert np.all((z[seen] > 0.1) & (z[seen] < 4.0))
        both = seen[1:] & seen[:-1]
        step = np.abs(np.diff(z))[both]
        figures.record(f"{name} palm depth step p95", 1e3 * float(np.percentile(step, 95)), "mm")
        assert np.percentile(step, 95) < 0.12


def test_a_mirrored_image_with_mirrored_true_tracks_the_same_hand(shared, passes, figures):
    """The slp clip flipped left-right (a selfie preview): with `mirrored = true` the
    tracked hand is the same physical hand: its wrist, mapped back, is nearer the unflipped
    clip's right wrist than its left. (Pose is not exactly mirror-symmetric: the two passes
    see the hand in different frames and place it some pixels apart.)"""
    name = "slp_pose_test_video.mp4"
    src = VideoFileSource(shared / "videos" / name, CameraConfig(), None, None)
    cfg = dataclasses.replace(POSE, mirrored=True)
    wrist = []
    with PoseDetector(cfg) as pose:
        for fr in src.frames():
            ph = pose.detect(np.ascontiguousarray(fr.rgb()[:, ::-1]))
            wrist.append(ph[0].px[WRIST] if ph else np.full(2, np.nan))
    width = fr.rgb().shape[1]
    src.close()
    wrist = np.array(wrist)
    wrist[:, 0] = width - wrist[:, 0]  # back into the unflipped image
    p = passes[name]
    both = np.isfinite(wrist[:, 0]) & np.isfinite(p.pose_wrist_px[:, 0])
    d = np.linalg.norm(wrist[both] - p.pose_wrist_px[both], axis=1) / width
    d_left = np.linalg.norm(wrist[both] - p.pose_left_wrist_px[both], axis=1) / width
    figures.record("mirrored: frames with the hand in both", 100 * both.mean(), "%")
    figures.record("mirrored: to the right wrist, median", 100 * float(np.median(d)),
                   "% of width")
    figures.record("mirrored: to the left wrist, median", 100 * float(np.median(d_left)),
                   "% of width")
    share = float(np.mean(d < d_left))
    figures.record("mirrored: nearer the right wrist", 100 * share, "%", ">= 90")
    assert both.sum() >= 20 and share >= 0.9


def test_pose_refuses_a_finger_point_and_the_factory_picks_the_model():
    with pytest.raises(InputError, match="palm or the wrist"):
        PoseDetector(TrackingConfig(model="pose", point="index_tip"))
    with open_detector(POSE) as det:
        assert isinstance(det, PoseDetector) and det.side == "right"
        assert list(HAND_POINTS[det.side]) == [16, 18, 20]
    with open_detector(TrackingConfig()) as det:
        assert isinstance(det, HandDetector)


@pytest.mark.bench
def test_perception_benchmark_puts_pose_beside_hands(shared, tmp_path, figures):
    import json

    from lfd_daemon.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "perception", "--json", str(out)]) == 0
    res = {e["name"]: e for e in json.loads(out.read_text())["perception"]}
    for key, e in res.items():
        figures.record(key, e["median"], e["unit"])
    assert {"hands_540x720_ms", "pose_540x720_ms", "pose_body_depth_ms"} <= set(res)
    assert all(0 < e["min"] <= e["median"] <= e["max"] for e in res.values())
    assert res["pose_540x720_ms"]["reference_name"] == "hands_540x720_ms"
