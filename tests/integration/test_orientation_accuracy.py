"""Hand orientation against synthetic truth with turning hands (issue 15, "What must be
shown", first item).

Every open-hand photo, its own seed and distance, made by `lfd-daemon synth --turn` (the hand
rolls up to ±60° in the image plane and tilts up to ±25° out of it, in perspective) and run
through `lfd-daemon process`; the hand frame and the rotation filter then run offline on the
landmarks it wrote (landmarks.npz, `xyz` in C), and must agree with what the session core
ran per frame and wrote (trajectory.csv, landmarks.npz, the triad in run.rrd).
Errors are split about the camera's optical axis: in-plane (the twist about z of
q_est ⊗ q_true⁻¹) and out-of-plane (the swing that remains). Nothing here was tuned on these
recordings: the filter's constants are physical (config.py), the palm template comes from
the other four photos.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.cli import main
from lfd_daemon.config import OrientationConfig
from lfd_daemon.filtering.rotation import HandOrientation
from lfd_daemon.perception.orientation import hand_frames, is_right_hand
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER, read_trajectory
from lfd_daemon.synth.truth import load_truth

from .rrd_read import values

CASES = (  # (photo, seed, distance m)
    ("11k_f_dorsal_open.jpg", 21, 0.6),
    ("11k_f_palmar_open.jpg", 22, 0.65),
    ("11k_m_dorsal_open.jpg", 23, 0.7),
    ("11k_m_palmar_open.jpg", 24, 0.75),
)
FPS = 15
DURATION_S = 7.0  # more than one roll period (3.5-5.5 s) and one tilt period (3-6 s)
Z = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="session")
def turning(shared, tmp_path_factory):
    """Each case synthesized and processed once; the orientation stage run on its landmarks."""
    out = []
    for photo, seed, dist in CASES:
        d = tmp_path_factory.mktemp(f"turn{seed}")
        assert main(["synth", "--photo", str(shared / "photos" / photo), "--out", str(d / "rec"),
                     "--seed", str(seed), "--distance", str(dist), "--fps", str(FPS),
                     "--duration", str(DURATION_S), "--no-audio", "--turn"]) == 0
        assert main(["process", "--source", str(d / "rec"), "--out", str(d / "run")]) == 0
        truth = load_truth(d / "rec")
        lm = np.load(d / "run" / "landmarks.npz")
        stage = HandOrientation(OrientationConfig())
        filtered, raw = [], []
        for t, xyz, det, hand in zip(lm["t"], lm["xyz"], lm["detected"], lm["handedness"],
                                     strict=True):
            filtered.append(stage.step(float(t), xyz if det else None, int(hand)))
            raw.append(stage.measured)
        out.append((f"{photo[4:-9]}/s{seed}", truth, lm, filtered, np.array(raw), d / "run"))
    return out


def test_truth_turns_as_asked_and_is_the_frame_of_the_true_landmarks(turning, figures):
    for name, truth, *_ in turning:
        assert truth.hand_quat is not None and truth.hand_quat.shape == (len(truth.t), 4)
        plane = truth.meta["orientation"]
        assert 40.0 <= plane["roll_deg"]["amplitude"] <= 60.0
        assert abs(plane["roll_deg"]["mean"]) + plane["roll_deg"]["amplitude"] <= 60.0
        for axis in ("tilt_x", "tilt_y"):
            assert 15.0 <= plane[axis]["amplitude_deg"] <= 25.0
        twist, swing = qt.swing_twist(qt.mul(truth.hand_quat, qt.conj(truth.hand_quat[0])), Z)
        figures.record(f"{name} truth roll span", np.degrees(np.ptp(twist)), "deg")
        figures.record(f"{name} truth tilt max", np.degrees(swing.max()), "deg")
        assert np.degrees(np.ptp(twist)) >= 60.0 and np.degrees(swing.max()) >= 15.0
        # The same definition on the true 3-D landmarks (which carry the palm's 8 mm bulge)
        right = is_right_hand({"Left": 0, "Right": 1}[plane["handedness_mediapipe"]])
        e = np.degrees(qt.angle(hand_frames(truth.landmarks_xyz, right), truth.hand_quat))
        assert np.median(e) < 3.0, name


def _errors(truth, filtered) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In-plane and out-of-plane error (deg) and the total, over frames with a track and the
    hand in view."""
    q = np.array([o.quat_wxyz for o in filtered])
    ok = np.array([o.valid for o in filtered]) & truth.hand_visible
    twist, swing = qt.swing_twist(qt.mul(q[ok], qt.conj(truth.hand_quat[ok])), Z)
    return (np.degrees(np.abs(twist)), np.degrees(swing),
            np.degrees(qt.angle(q[ok], truth.hand_quat[ok])))


def test_filtered_hand_frame_in_plane_and_out_of_plane_errors(turning, figures):
    pooled = [], []
    for name, truth, _, filtered, _, _ in turning:
        inplane, outplane, _ = _errors(truth, filtered)
        valid = np.mean([o.valid for o, v in zip(filtered, truth.hand_visible, strict=True) if v])
        pooled[0].append(inplane)
        pooled[1].append(outplane)
        figures.record(f"{name} in-plane median", np.median(inplane), "deg", "<= 5")
        figures.record(f"{name} in-plane p95", np.percentile(inplane, 95), "deg", "<= 12")
        figures.record(f"{name} out-of-plane median", np.median(outplane), "deg", "<= 12")
        figures.record(f"{name} valid in view", 100 * valid, "%", ">= 95")
        assert np.median(inplane) <= 5 and np.percentile(inplane, 95) <= 12, name
        assert np.median(outplane) <= 12, name
        assert valid >= 0.95, name
    figures.record("all in-plane median", np.median(np.concatenate(pooled[0])), "deg", "<= 5")
    figures.record("all in-plane p95", np.percentile(np.concatenate(pooled[0]), 95), "deg",
                   "<= 12")
    figures.record("all out-of-plane median", np.median(np.concatenate(pooled[1])), "deg",
                   "<= 12")


def test_no_frame_flips_by_180_degrees(turning, figures):
    for name, truth, _, filtered, raw, _ in turning:
        _, _, total = _errors(truth, filtered)
        seen = np.isfinite(raw).all(axis=1) & truth.hand_visible
        raw_err = np.degrees(qt.angle(raw[seen], truth.hand_quat[seen]))
        figures.record(f"{name} worst filtered", total.max(), "deg", "< 90")
        figures.record(f"{name} worst unfiltered", raw_err.max(), "deg", "< 90")
        assert total.max() < 90 and raw_err.max() < 90, name
        q = np.array([o.quat_wxyz for o in filtered])
        step = np.degrees(qt.angle(q[1:], q[:-1]))
        assert np.nanmax(step) < 45, f"{name}: the filtered frame jumped {np.nanmax(step):.0f}°"


def test_tip_position_on_turning_hands(turning, figures):
    """The tracked point through the unchanged position path, on the turning hands."""
    for name, truth, _, _, _, run in turning:
        traj = read_trajectory(Path(run) / "trajectory.csv")
        ok = (traj[:, 7] == 1) & truth.hand_visible
        e = np.linalg.norm(traj[ok, 1:4] - truth.tip_xyz[ok], axis=1) * 1e3
        figures.record(f"{name} tip median", np.median(e), "mm", "<= 10")
        figures.record(f"{name} tip p95", np.percentile(e, 95), "mm", "<= 25")
        assert np.median(e) <= 10 and np.percentile(e, 95) <= 25, name


def test_session_wrote_the_orientation_the_offline_stage_computes(turning, figures):
    """trajectory.csv's qw..wz and landmarks.npz's raw hand frame are, frame for frame, the
    stage run offline on the landmarks; the Rerun triad follows the filtered frame."""
    cols = TRAJECTORY_HEADER.split(",")
    iq, iw = cols.index("qw"), cols.index("wx")
    for name, _, lm, filtered, raw, run in turning:
        traj = read_trajectory(Path(run) / "trajectory.csv")
        q = np.array([o.quat_wxyz for o in filtered])
        w = np.array([o.angvel_radps for o in filtered])
        np.testing.assert_array_equal(traj[:, iq:iq + 4], q, err_msg=name)
        np.testing.assert_array_equal(traj[:, iw:iw + 3], w, err_msg=name)
        np.testing.assert_array_equal(lm["hand_quat_raw"], raw, err_msg=name)
        valid = np.isfinite(q).all(axis=1)
        figures.record(f"{name} orientation rows", 100 * valid.mean(), "%")
        assert valid.mean() > 0.9 and np.isnan(q[~valid]).all(), name
        palm = np.isfinite(lm["xyz"][:, [0, 5, 9, 13, 17]]).all(axis=2).any(axis=1)
        drawn = valid & lm["detected"] & palm  # a triad needs the palm in view
        t, quats = values(Path(run) / "run.rrd", "/world/camera/hand/frame", "RotationQuat")
        shown = np.array([len(v) == 4 for v in quats])  # the rest are clears (empty)
        np.testing.assert_allclose(t[shown], lm["t"][drawn], atol=1e-6, err_msg=name)
        assert shown.sum() < len(t) or drawn.all(), name
        got = np.array([v for v in quats if len(v) == 4])[:, [3, 0, 1, 2]]  # xyzw → wxyz
        np.testing.assert_allclose(np.abs(np.sum(got * q[drawn], axis=1)), 1.0, atol=1e-5)
