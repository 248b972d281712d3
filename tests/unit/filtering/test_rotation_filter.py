"""The orientation filter on SO(3): it smooths, estimates the angular velocity, gates a
flipped frame out, restarts after a sustained jump, coasts, and fits the per-frame budget."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lfd_daemon import quaternion as qt
from lfd_daemon.bench.filters import orientation_ms_per_frame, turning_hand
from lfd_daemon.config import OrientationConfig
from lfd_daemon.filtering.rotation import HandOrientation, RotationFilter

CFG = OrientationConfig()
W_TRUE = np.array([0.5, -0.3, 1.0])  # rad/s in C


def _stream(n: int = 600, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constant angular velocity at 30 Hz; noise at the configured stds per axis of C."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    q0 = qt.exp(np.array([0.3, -1.0, 0.4]))
    truth = qt.mul(qt.exp(t[:, None] * W_TRUE), q0)
    std = np.array([CFG.tilt_std_rad, CFG.tilt_std_rad, CFG.roll_std_rad])
    z = qt.mul(qt.exp(rng.normal(size=(n, 3)) * std), truth)
    return t, z, truth


def _run(f: RotationFilter, t: np.ndarray, z: np.ndarray) -> list:
    return [f.step(float(ti), zi) for ti, zi in zip(t, z, strict=True)]


def test_smooths_and_estimates_the_angular_velocity() -> None:
    t, z, truth = _stream()
    out = _run(RotationFilter(CFG), t, z)
    q = np.array([o.quat_wxyz for o in out])
    w = np.array([o.angvel_radps for o in out])
    raw = np.degrees(qt.angle(z, truth))[60:]
    err = np.degrees(qt.angle(q, truth))[60:]
    assert np.median(err) < 0.7 * np.median(raw)
    assert np.allclose(np.median(w[60:], axis=0), W_TRUE, atol=0.1)  # unbiased
    finite_diff = qt.log(qt.mul(z[1:], qt.conj(z[:-1]))) * 30.0
    rms = np.sqrt(np.mean(np.sum((w[60:] - W_TRUE) ** 2, axis=1)))
    rms_fd = np.sqrt(np.mean(np.sum((finite_diff[60:] - W_TRUE) ** 2, axis=1)))
    assert rms < 0.3 * rms_fd
    assert all(o.valid and o.accepted for o in out)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.99)  # a continuous sign


def test_a_flipped_frame_is_gated_out_and_a_lasting_jump_restarts() -> None:
    t, z, truth = _stream(200)
    flip = qt.exp(np.array([np.pi, 0.0, 0.0]))
    bad = z.copy()
    bad[100] = qt.mul(z[100], flip)  # the palm read mirrored for one frame
    bad[150:] = qt.mul(z[150:], qt.exp(np.array([0.0, 0.0, 1.2])))  # a lasting 69° jump
    f = RotationFilter(CFG)
    out = _run(f, t, bad)
    assert not out[100].accepted
    assert np.degrees(qt.angle(out[100].quat_wxyz, out[99].quat_wxyz)) < 5  # predicted only
    assert np.degrees(qt.angle(out[100].quat_wxyz, truth[100])) < 10
    restart = next(i for i in range(150, 200) if out[i].accepted)
    assert restart - 150 == CFG.reinit_frames - 1
    assert np.degrees(qt.angle(out[restart].quat_wxyz, bad[restart])) < 1e-9


def test_coasts_on_the_angular_velocity_then_loses_the_track() -> None:
    coast_err, hold_err = [], []
    for seed in range(10):
        t, z, truth = _stream(200, seed)
        f = RotationFilter(CFG)
        last = _run(f, t[:150], z[:150])[-1].quat_wxyz
        coast = [f.step(float(ti), None) for ti in t[150:165]]
        assert all(o.coasting and o.valid for o in coast[:9])  # 0.3 s at 30 Hz
        assert not coast[-1].valid and np.isnan(coast[-1].quat_wxyz).all()
        assert f.step(float(t[170]), z[170]).valid  # a new track starts at the next frame
        q = np.array([o.quat_wxyz for o in coast[:9]])
        coast_err.append(np.degrees(qt.angle(q, truth[150:159])).mean())
        hold_err.append(np.degrees(qt.angle(np.tile(last, (9, 1)), truth[150:159])).mean())
    assert np.mean(coast_err) < 0.75 * np.mean(hold_err)


def test_measurement_noise_is_anisotropic_in_the_camera_axes() -> None:
    """Roll about the viewing axis is trusted more than tilt: a step about z is followed
    faster than the same step about x."""
    gains = []
    for axis in (np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])):
        f = RotationFilter(dataclasses.replace(CFG, ang_accel_std=1.0))
        for k in range(60):
            f.step(k / 30.0, np.array([1.0, 0.0, 0.0, 0.0]))
        out = f.step(2.0, qt.exp(0.1 * axis))
        gains.append(np.linalg.norm(qt.log(out.quat_wxyz)) / 0.1)
    assert 1.0 > gains[0] > 1.3 * gains[1] > 0.0


def test_stage_follows_a_turning_hand() -> None:
    ts, xyz, truth = turning_hand(np.random.default_rng(3), 600)
    stage = HandOrientation(CFG)
    q = np.array([stage.step(float(t), x, 0).quat_wxyz for t, x in zip(ts, xyz, strict=True)])
    err = np.degrees(qt.angle(q, truth))[30:]
    assert np.median(err) < 3 and err.max() < 10


def test_orientation_stage_within_budget(figures) -> None:
    ms = orientation_ms_per_frame(frames=1000)
    figures.record("orientation_ms", ms, "ms/frame", "<= 0.3")
    assert ms <= 0.3


@pytest.mark.bench
def test_orientation_benchmark_through_the_cli(tmp_path, figures) -> None:
    import json

    from lfd_daemon.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "filtering", "--json", str(out)]) == 0
    ms = next(e["median"] for e in json.loads(out.read_text())["filtering"]
              if e["name"] == "orientation_ms")
    figures.record("orientation_ms (bench)", ms, "ms/frame", "<= 0.3")
    assert ms <= 0.3
