"""Pinch to the fingers over Zenoh (issue 15, "What must be shown", third item, the pinch):
`lfd-daemon run --mode teleop` with `[teleop] gripper = "pinch"` on a `synth --pinch`
recording drives the real sim process on loopback; the width it commands follows the truth
aperture (mapped as the daemon maps it) within 10 mm RMS, and so does the sim's gripper.

The recording's hand is an open-hand photo whose thumb and index are warped together
(synth/pinch.py); MediaPipe sees the warped image, the depth is the rendered one. The warp
was shaped on 11k_m_dorsal (seed 31) and 11k_f_palmar (seed 7); this test runs another photo
and seed. `run` paces the recording in real time and drops what it has no time for, so
trajectory rows are matched to truth frames by their time. Commanded widths are the targets
on `lfd/<robot>/target` (target k is the k-th trajectory row with a point); the sim's are its
robot states, matched to a row by the target sequence number they echo.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.messages import RobotState
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.synth.truth import load_truth
from lfd_daemon.transport.codec import decode_state, decode_target
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import T_TELEOP, Daemon, check_files, write_config
from .rrd_read import values

PHOTO = "11k_m_palmar_open.jpg"  # not one the warp was shaped on
SEED = 41


@pytest.fixture(scope="module")
def pinching(shared, tmp_path_factory):
    rec = tmp_path_factory.mktemp("pinch") / "rec"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(rec),
                 "--seed", str(SEED), "--fps", "15", "--no-audio", "--pinch"]) == 0
    return rec


def _width(cfg, aperture_m: np.ndarray) -> np.ndarray:
    """The daemon's map of an aperture onto a width, without the hysteresis."""
    tc = cfg.teleop
    frac = (aperture_m - tc.pinch_closed_m) / (tc.pinch_open_m - tc.pinch_closed_m)
    return np.clip(frac, 0.0, 1.0) * cfg.robot.gripper_max_width_m


def test_pinch_width_follows_the_truth_aperture(pinching, tmp_path, figures):
    truth = load_truth(pinching)
    assert truth.aperture_m is not None and truth.openness is not None
    lm_t = truth.landmarks_xyz
    np.testing.assert_allclose(truth.aperture_m, np.linalg.norm(lm_t[:, 4] - lm_t[:, 8], axis=1),
                               atol=3e-6)  # the aperture is that of the landmarks
    grasp = [s["t"] for s in truth.segments if s["label"] == "grasp"]
    assert grasp and truth.openness[np.searchsorted(truth.t, grasp[0])] < 0.05  # closed by then
    ep = free_tcp_endpoint()
    cfg_path = write_config(tmp_path, ep, T_TELEOP, '[teleop]\ngripper = "pinch"\n')
    cfg = load_config(cfg_path)
    states: list[RobotState] = []
    raw_targets: list[bytes] = []
    keys = Keys()
    zc = session_config(cfg.zenoh, "node")
    zc.insert_json5("mode", '"client"')  # the sim (a router) routes the daemon's targets to it
    with SimProcess(listen=ep, config=cfg_path), open_session(zc) as z:
        subs = [z.declare_subscriber(keys.state,
                                     lambda s: states.append(decode_state(s.payload.to_bytes()))),
                z.declare_subscriber(keys.target,
                                     lambda s: raw_targets.append(s.payload.to_bytes()))]
        d = Daemon(tmp_path, cfg_path, "--source", str(pinching), "--mode", "teleop")
        out = d.session()
        rc, err = d.wait()
        time.sleep(0.3)
        for s in subs:
            s.undeclare()
    assert rc == 0, err
    targets = [decode_target(b) for b in raw_targets]
    traj, summary = check_files(out)
    tele = summary["teleop"]
    assert tele["robot_rejected"] == 0
    rows = np.flatnonzero(traj[:, 7] == 1)  # target k is the k-th row with a point
    frame = np.searchsorted(truth.t, traj[:, 0] - 1e-6)  # `run` may drop frames: by time
    np.testing.assert_allclose(truth.t[frame], traj[:, 0], atol=1e-6)
    want = _width(cfg, truth.aperture_m)[frame]  # per trajectory row
    aperture = truth.aperture_m[frame]
    pose = [t for t in targets if t.kind == 1 and 0 < t.seq <= len(rows)]
    assert len(pose) >= 0.9 * tele["targets_sent"]  # DROP: a target may be lost, rarely
    cmd = np.array([t.gripper_width for t in pose])
    row = rows[[t.seq - 1 for t in pose]]
    seen_cmd = np.isfinite(cmd)  # NaN (unchanged) while the filter coasts: no pinch seen
    assert seen_cmd.mean() >= 0.9
    err_cmd = (cmd[seen_cmd] - want[row[seen_cmd]]) * 1000.0
    # the sim's fingers after the first second (they start fully open, 0.1 m/s at most)
    t0 = traj[rows[0], 0] + 1.0
    sim = [(s.gripper_width, rows[s.last_seq - 1]) for s in states
           if 0 < s.last_seq <= len(rows) and traj[rows[s.last_seq - 1], 0] >= t0]
    err_sim = np.array([(w - want[r]) * 1000.0 for w, r in sim])

    # the raw perception: MediaPipe's tips at their depth, before the filter
    lm = np.load(out / "landmarks.npz")
    raw = np.linalg.norm(lm["xyz"][:, 4] - lm["xyz"][:, 8], axis=1)
    seen = np.isfinite(raw)
    err_raw = (raw[seen] - aperture[seen]) * 1000.0

    def rms(e: np.ndarray) -> float:
        return float(np.sqrt(np.mean(e**2)))

    span = float(np.ptp(aperture[row])) * 1000.0
    figures.record("pinch: truth aperture span", span, "mm", ">= 40")
    figures.record("pinch: raw aperture error median |e|", float(np.median(np.abs(err_raw))),
                   "mm")
    figures.record("pinch: raw aperture error p95 |e|",
                   float(np.percentile(np.abs(err_raw), 95)), "mm")
    figures.record("pinch: commanded width error RMS", rms(err_cmd), "mm", "<= 10")
    figures.record("pinch: commanded width error p95 |e|",
                   float(np.percentile(np.abs(err_cmd), 95)), "mm")
    figures.record("pinch: sim gripper width error RMS (after 1 s)", rms(err_sim), "mm",
                   "<= 10")
    figures.record("pinch: targets compared", len(err_cmd), "targets")
    assert len(err_cmd) > 30 and span >= 40.0  # the hand did close and open
    assert rms(err_cmd) <= 10.0
    assert rms(err_sim) <= 10.0

    # Rerun: the filtered aperture as a scalar, one per tracked frame
    t_ap, ap = values(out / "run.rrd", "/hand/aperture", "Scalar")
    assert len(ap) == len(rows)
    np.testing.assert_allclose(t_ap, traj[rows, 0], atol=1e-6)
    assert np.all((np.array(ap, float) > 0.0) & (np.array(ap, float) < 0.2))
