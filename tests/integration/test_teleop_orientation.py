"""6-DoF teleop over Zenoh (issue 15, "What must be shown", third item): `lfd-daemon run
--mode teleop` on a `synth --turn` recording drives the real sim process on loopback; the
gripper's yaw follows the hand's turn about the base z with `orientation = "yaw"`, and with
`"full"` its tilt from vertical stays within `max_tilt_deg`.

The hand's turn is read back from the run's own trajectory.csv (the filtered frame the clutch
was given); the gripper's from the sim's robot states (the TCP's measured orientation).
"""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.cli import main
from lfd_daemon.session.runfiles import TRAJECTORY_HEADER

from .daemon_run import T_TELEOP, teleop

Z = np.array([0.0, 0.0, 1.0])
COLS = TRAJECTORY_HEADER.split(",")


@pytest.fixture(scope="module")
def turning(shared, tmp_path_factory):
    rec = tmp_path_factory.mktemp("turn") / "rec"
    assert main(["synth", "--photo", str(shared / "photos" / "11k_m_dorsal_open.jpg"),
                 "--out", str(rec), "--seed", "31", "--fps", "15", "--duration", "6",
                 "--no-audio", "--turn"]) == 0
    return rec


def _teleop(tmp_path, rec, mode: str, max_tilt_deg: float = 30.0):
    r = teleop(tmp_path, rec, f'[teleop]\norientation = "{mode}"\nmax_tilt_deg = {max_tilt_deg}\n')
    return r.cfg, r.traj, r.summary["teleop"], r.states


def _yaw(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return qt.swing_twist(qt.mul(q, qt.conj(ref)), Z)[0]


def test_yaw_mode_gripper_follows_the_hand_s_yaw(turning, tmp_path, figures):
    cfg, traj, tele, states = _teleop(tmp_path, turning, "yaw")
    assert tele["robot_rejected"] == 0 and tele["tilt_clamped"] == 0
    q_bc = qt.from_matrix(np.asarray(T_TELEOP)[:3, :3])
    q = traj[:, COLS.index("qw"):COLS.index("qz") + 1]
    has_q = np.isfinite(q).all(axis=1)
    arm = int(np.argmax(has_q))
    assert has_q[arm:].all()  # one orientation track: armed once
    hand_w = qt.mul(q_bc, q)
    hand_yaw = np.full(len(traj), np.nan)
    hand_yaw[arm:] = _yaw(hand_w[arm:], hand_w[arm])
    rows = np.flatnonzero(traj[:, 7] == 1)  # target k is the k-th row with a point
    down = np.asarray(cfg.robot.gripper_down_quat_wxyz, float)
    t0 = traj[rows[0], 0] + 1.0
    err, span = [], []
    for s in states:
        if not 0 < s.last_seq <= tele["targets_sent"]:
            continue
        row = rows[s.last_seq - 1]
        if traj[row, 0] < t0 or not np.isfinite(hand_yaw[row]):
            continue
        d = float(_yaw(s.ee_quat_wxyz, down) - hand_yaw[row])
        err.append(np.degrees((d + np.pi) % (2 * np.pi) - np.pi))
        span.append(np.degrees(hand_yaw[row]))
    err = np.array(err)
    rms = float(np.sqrt(np.mean(err**2)))
    figures.record("teleop yaw: hand yaw span", float(np.ptp(span)), "deg", ">= 20")
    figures.record("teleop yaw: gripper yaw error RMS", rms, "deg", "<= 8")
    figures.record("teleop yaw: states compared", len(err), "states")
    assert len(err) > 100 and np.ptp(span) >= 20.0  # the hand did turn about the base z
    assert rms <= 8.0


def test_full_mode_tilt_stays_within_its_limit(turning, tmp_path, figures):
    limit = 20.0
    cfg, _, tele, states = _teleop(tmp_path, turning, "full", limit)
    assert tele["robot_rejected"] == 0
    down = np.asarray(cfg.robot.gripper_down_quat_wxyz, float)
    tilt = np.degrees([qt.swing_twist(qt.mul(s.ee_quat_wxyz, qt.conj(down)), Z)[1]
                       for s in states])
    figures.record("teleop full: gripper tilt max", float(tilt.max()), "deg", f"<= {limit} + 2")
    figures.record("teleop full: targets tilt-clamped", tele["tilt_clamped"], "frames")
    assert tele["tilt_clamped"] > 0  # the hand's ±60° roll does exceed the limit
    assert tilt.max() <= limit + 2.0  # the arm's own tracking error on top of the reference
