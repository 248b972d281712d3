"""Typed configuration: `configs/default.toml` → one frozen dataclass per stage.

Everything is validated before any device opens. A wrong key or value raises `ConfigError`
naming the key and the valid keys or values. Environment variables override paths.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from lfd_daemon.errors import ConfigError

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = REPO_ROOT / "configs" / "default.toml"

def _range(lo: float, hi: float, open_lo: bool = False) -> dict[str, Any]:
    return {"range": (lo, hi, open_lo)}


def within(default: Any, lo: float, hi: float) -> Any:
    """A field whose value (each element of a tuple, each value of a table) is in [lo, hi]."""
    return field(default=default, metadata=_range(lo, hi))


def above(default: Any, lo: float, hi: float) -> Any:
    """A field whose value is in (lo, hi]."""
    return field(default=default, metadata=_range(lo, hi, True))


TrackedPoint = Literal["index_tip", "pinch", "palm", "wrist"]
TrackingModel = Literal["hands", "pose"]


@dataclass(frozen=True)
class CameraConfig:
    hfov_deg: float = above(60.0, 0, 179)  # webcam/video field of view when no intrinsics are given
    fps: float = above(30.0, 0, 1000)  # image folders without timestamps
    max_depth_m: float = above(1.0, 0, 20)  # the source paper's clip distance
    width: int = within(640, 1, 16384)
    height: int = within(480, 1, 16384)
    # fx, fy, cx, cy (px) from `calibrate`, else from the FOV
    intrinsics: tuple[float, ...] = within((), -1e5, 1e5)
    # width, height the intrinsics were measured at
    intrinsics_size: tuple[int, ...] = within((), 1, 16384)
    # k1, k2, p1, p2, k3 (OpenCV) from `calibrate`
    distortion: tuple[float, ...] = within((), -1000, 1000)


@dataclass(frozen=True)
class TrackingConfig:
    point: TrackedPoint = "index_tip"
    max_num_hands: int = within(1, 1, 4)
    model_complexity: int = within(1, 0, 1)
    min_detection_confidence: float = within(0.5, 0, 1)
    min_tracking_confidence: float = within(0.5, 0, 1)
    # wrist → middle MCP of an adult hand, for monocular depth
    hand_size_m: float = within(0.085, 0.03, 0.3)
    hand_photo: str = ""  # a close-up of the user's open hand: its proportions, for monocular depth
    depth_band_m: float = above(0.03, 0, 1)  # keep pixels within ± this of the hand's median depth
    depth_percentile: float = within(20.0, 0, 100)
    tip_fraction: float = within(0.25, 0, 1)  # sample the tip a quarter of the way from TIP to DIP
    outlier_m: float = above(0.05, 0, 1)  # a landmark depth this far from the hand's is not used
    model: TrackingModel = "hands"  # MediaPipe Hands, or Pose (its full model; palm or wrist only)
    hand: Literal["right", "left"] = "right"  # pose: the person's hand that is tracked
    mirrored: bool = False  # pose: the image is flipped left-right (a selfie preview)
    # pose: shoulder joint to shoulder joint, for monocular depth
    shoulder_width_m: float = within(0.38, 0.2, 0.8)
    min_visibility: float = within(0.5, 0, 1)  # pose: wrist, index and pinky at least this visible


@dataclass(frozen=True)
class KalmanConfig:
    accel_std: float = above(8.0, 0, 1000)  # m/s², white-acceleration process noise
    meas_std_m: float = above(0.004, 0, 1)  # depth measurement std at 1 m (grows with z²)
    px_std_m: float = above(0.002, 0, 1)  # lateral std from pixel noise at 1 m
    monocular_std_m: float = above(0.03, 0, 1)  # monocular depth std
    other_landmarks_std_m: float = above(0.012, 0, 1)
    gate_chi2: float = above(16.27, 0, 10000)  # χ²(3) at p = 0.001
    # predict-only this long without a detection, then lose the track
    max_coast_s: float = above(0.3, 0, 10)
    init_vel_std_mps: float = above(1.0, 0, 100)  # velocity std of a new track (it starts at rest)
    # a landmark gated out this many frames in a row restarts there
    reinit_frames: int = within(3, 1, 1000)
    reinit_s: float = above(0.15, 0, 10)  # ... or gated out for this long


@dataclass(frozen=True)
class OrientationConfig:
    """The hand frame's filter on SO(3) (filtering/rotation.py); angles in C's axes."""

    # rad/s², white angular acceleration (a 60° turn in 1 s peaks at 6)
    ang_accel_std: float = above(8.0, 0, 1000)
    # measurement std about the viewing axis (from the pixels)
    roll_std_rad: float = above(0.05, 0, 3.2)
    tilt_std_rad: float = above(0.12, 0, 3.2)  # about the image's axes (from the depth readings)
    gate_chi2: float = above(16.27, 0, 10000)  # χ²(3) at p = 0.001
    # predict-only this long without a frame, then lose the track
    max_coast_s: float = above(0.3, 0, 10)
    # rad/s, angular-velocity std of a new track (at rest)
    init_angvel_std: float = above(3.0, 0, 100)
    # a frame gated out this many times in a row restarts there
    reinit_frames: int = within(5, 1, 1000)
    reinit_s: float = above(0.25, 0, 10)  # ... or gated out for this long


@dataclass(frozen=True)
class TeleopConfig:
    """How the hand's orientation turns the gripper (teleop.OrientationClutch) and what sets
    its width (teleop.PinchGripper)."""

    # full: every relative turn; yaw: only about the base's z (pick-and-place); off: none
    orientation: Literal["full", "yaw", "off"] = "yaw"
    # deg, the gripper's approach axis at most this far from straight down (beyond: clamped)
    max_tilt_deg: float = within(30.0, 0, 90)
    # voice: "grasp" closes, "release" opens; pinch: the thumb-index aperture sets the width;
    # both: the pinch while it is seen, the keywords while it is not
    gripper: Literal["voice", "pinch", "both"] = "voice"
    # m, thumb tip → index tip at (and below) which the gripper is closed ...
    pinch_closed_m: float = within(0.02, 0, 0.2)
    # ... and at (and above) which it is fully open; linear between
    pinch_open_m: float = within(0.10, 0, 0.3)
    # m of width: it moves once the pinch's width has moved this far (no chatter at rest)
    pinch_hysteresis_m: float = within(0.004, 0, 0.05)


@dataclass(frozen=True)
class SegmentationConfig:
    smooth_accel_std: float = above(1.5, 0, 1000)  # m/s², RTS smoother's white-acceleration noise
    # std the smoother gives each filtered position (hand jitter)
    smooth_meas_std_m: float = above(0.005, 0, 1)
    # move/position split: peak prominence ≥ this × window peak
    prominence_frac: float = above(0.3, 0, 1)
    min_samples: int = within(3, 3, 10000)  # tracked samples a continuous segment needs
    # a longer track gap inside grasp→release drops move and position
    max_gap_s: float = above(1.0, 0, 60)
    # state history kept; a longer segment keeps its last part
    max_window_s: float = above(120.0, 0, 3600)


@dataclass(frozen=True)
class CalibrationConfig:
    # a camera 15 cm behind the base and 30 cm up, looking along the base's x axis: a hand
    # 0.45-0.75 m in front of it is inside the robot's workspace (until `calibrate` runs)
    T_base_camera: tuple[tuple[float, ...], ...] = (
        (0.0, 0.0, 1.0, -0.15),
        (-1.0, 0.0, 0.0, 0.0),
        (0.0, -1.0, 0.0, 0.3),
        (0.0, 0.0, 0.0, 1.0),
    )


@dataclass(frozen=True)
class RerunConfig:
    """Image rates and quality in the run file: a 10-minute 30 fps 640×480 session stays
    under 300 MB with these (test_viewer_cost); the live hand and robot are not decimated."""

    depth_hz: float = above(0.5, 0, 100)
    image_hz: float = above(5.0, 0, 1000)
    jpeg_quality: int = within(70, 1, 100)


@dataclass(frozen=True)
class ZenohConfig:
    prefix: str = "lfd"  # first key chunk(s) of every key (DESIGN.md, Zenoh)
    robot: str = "panda"  # one key chunk: lfd/<robot>/target
    listen: str = "tcp/127.0.0.1:7447"  # where the sim listens
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)  # where every other node connects
    retry_init_ms: int = within(100, 1, 60000)  # connect retry period, doubling up to retry_max_ms
    retry_max_ms: int = within(500, 1, 600000)
    # sim → lfd/<robot>/state (plus one right after a new target)
    state_hz: float = above(250.0, 0, 1000)
    # sim → lfd/health/sim (rates, real-time factor, counters)
    health_hz: float = above(1.0, 0, 100)
    config_file: str = ""  # optional zenoh JSON5 (router mode, TLS, access control) as the base

    def for_robot(self, robot: str | None) -> ZenohConfig:
        """This config for another robot name (a command's `--robot`), or as it is."""
        return self if robot is None else dataclasses.replace(self, robot=robot)


@dataclass(frozen=True)
class RobotConfig:
    """The simulated Panda's 1 kHz loop: impedance gains, target safety, scene defaults."""

    stiffness_trans_npm: float = above(1500.0, 0, 10000)  # K_t, N/m (DESIGN.md starting point)
    stiffness_rot_nmprad: float = above(150.0, 0, 1000)  # K_r, Nm/rad
    # posture spring towards home_q, in the null space
    nullspace_stiffness_nmprad: float = within(10.0, 0, 1000)
    # cap on Λ's eigenvalues (kg, kg·m²) near singularities
    max_task_inertia: float = above(200.0, 0, 10000)
    # refresh Λ, sqrtm(Λ) and the null-space projector at 250 Hz
    lambda_refresh_steps: int = within(4, 1, 1000)
    # 1 Nm per ms on the torque excluding gravity
    torque_rate_nm_per_s: float = above(1000.0, 0, 100000)
    # a repulsive spring acts within this of a joint limit
    joint_limit_margin_rad: float = within(0.15, 0, 1)
    joint_limit_stiffness_nmprad: float = within(1000.0, 0, 100000)
    joint_limit_damping_nmsprad: float = within(10.0, 0, 10000)
    # the pose error is saturated: an unreachable reference
    max_error_trans_m: float = above(0.05, 0, 1)
    # pulls with at most K·this, not into a joint limit
    max_error_rot_rad: float = above(0.5, 0, 3.2)
    # saturations of Λ·(a_ref − J̇·q̇): ~3× what a path at the speed limits needs
    max_feedforward_force_n: float = within(60.0, 0, 1000)
    max_feedforward_torque_nm: float = within(6.0, 0, 100)
    # kg: along directions of Λ heavier than this (near a singularity) the damping design
    # uses this much and the feed-forward fades out (gone at 2×)
    singular_inertia: float = above(50.0, 0, 10000)
    # reference limits, well below Franka's 1.7 m/s, 13 m/s², 6500 m/s³ and 2.5 rad/s (and
    # bounded by them)
    max_speed_mps: float = above(1.0, 0, 1.7)
    max_accel_mps2: float = above(4.0, 0, 13)
    max_jerk_mps3: float = above(1000.0, 0, 6500)
    max_angular_speed_radps: float = above(1.0, 0, 2.5)
    max_angular_accel_radps2: float = above(10.0, 0, 25)  # Franka's rotational: 25 rad/s²
    # deg, a target's approach axis at most this far from gripper-down (beyond: clamped, counted)
    max_tilt_deg: float = within(45.0, 0, 90)
    # deadman/hold brake the reference at this × max_accel: the arm lags at the onset
    # (torque-rate limit) and then brakes up to ~9 % harder
    brake_accel_fraction: float = above(0.9, 0, 1)
    # the base-frame box the TCP reference stays in: all of it reachable gripper down with
    # 0.15 rad to spare at every joint (the arm's reach, not the table's, bounds it)
    workspace_min_m: tuple[float, float, float] = within((0.3, -0.35, 0.015), -2, 2)
    workspace_max_m: tuple[float, float, float] = within((0.6, 0.35, 0.5), -2, 2)
    # targets farther than this outside the box are rejected
    workspace_reject_m: float = within(0.1, 0, 1)
    max_target_speed_mps: float = above(3.0, 0, 10)  # a target velocity above this is rejected
    deadman_s: float = above(0.2, 0, 10)  # no valid pose target this long → decelerate, then hold
    # received longer ago than this (sim clock) → dropped
    max_target_age_s: float = above(0.1, 0, 10)
    # a live stream's seq jumping further ahead → rejected
    max_seq_jump: int = within(1000, 1, 2**32)
    # first guess of the target period, then measured
    target_period_s: float = above(1.0 / 30.0, 0, 1)
    gripper_speed_mps: float = above(0.1, 0, 1)  # width command rate limit
    gripper_max_width_m: float = above(0.08, 0, 0.08)  # the Franka Hand opens 0.08 m at most
    home_q: tuple[float, ...] = within(
        (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398), -3.2, 3.2)
    gripper_down_quat_wxyz: tuple[float, float, float, float] = within((0.0, 1.0, 0.0, 0.0), -1, 1)
    # reset's default, on the table
    object_pos_m: tuple[float, float, float] = within((0.5, 0.0, 0.02), -2, 2)


@dataclass(frozen=True)
class DmpConfig:
    """DMP learning (DESIGN.md, Skills): weights per skill, statistics in a canonical frame.
    The fields of `skills.DmpParams` (which adds the basis' fixed constants)."""

    n_weights: int = within(50, 2, 1000)  # Gaussians per dimension, evenly spaced in time
    n_samples: int = within(200, 2, 10000)  # every segment is resampled onto this many samples
    alpha_y: float = above(25.0, 0, 1000)  # D of the transformation system; K = alpha_y * beta_y
    beta_y: float = above(6.25, 0, 1000)  # alpha_y / 4: critically damped
    ridge: float = within(1e-6, 0, 1000)  # added once to the accumulated Phi^T Phi
    dt_s: float = within(0.001, 1e-4, 0.1)  # rollout step
    min_duration_s: float = above(0.25, 0, 60)  # shorter segments are rejected
    min_samples: int = within(8, 2, 10000)  # segments with fewer samples are rejected


@dataclass(frozen=True)
class SkillsConfig(DmpConfig):
    """`[skills]`: the DMP constants and the task library's quality gate
    (lfd_daemon/library/quality.py)."""

    # canonical-frame RMS distance from the mean shape (spans)
    gate_max_shape: float = above(0.25, 0, 10)
    gate_max_duration_ratio: float = within(1.5, 1, 100)  # duration / mean in [1/this, this]
    gate_min_valid: float = within(0.8, 0, 1)  # share of the segment's frames with a valid track


@dataclass(frozen=True)
class SynthConfig:
    width: int = within(424, 16, 4096)
    height: int = within(240, 16, 4096)
    fps: float = within(15.0, 1, 240)
    hfov_deg: float = within(69.4, 10, 170)  # a D435-class colour camera
    # the hand's typical depth; it varies ± 8 cm about this
    distance_m: float = within(0.65, 0.2, 2.0)
    cycles: int = within(1, 1, 100)  # pick-and-place cycles
    depth_noise_mm: float = within(2.5, 0, 100)  # σ(z) = this × z² (z in m)
    dropout_s: float = within(0.3, 0, 10)  # fingertip depth missing while the hand stays visible
    misregistration_s: float = within(0.4, 0, 10)  # depth shifted against colour ...
    # ... by this many pixels
    misregistration_px: tuple[float, float] = within((20.0, 30.0), -1000, 1000)
    no_hand_s: float = within(0.15, 0, 10)  # no hand in the image
    snr_db: float = within(20.0, -20, 100)  # speech over room noise


VoiceEngine = Literal["auto", "vosk", "pocketsphinx", "enrolled", "transcript"]


def _default_keywords() -> dict[str, dict[str, tuple[str, ...]]]:
    return {"en": {"grasp": ("grasp",), "release": ("release",)},
            "ko": {"grasp": ("잡아",), "release": ("놓아",)}}


def _default_fillers() -> dict[str, tuple[str, ...]]:
    return {"en": ("the", "a", "and", "it", "now", "okay", "this", "that", "here", "there"),
            "ko": ("아니", "사람", "학교", "그래", "지금", "여기", "이거", "오늘", "시간")}


@dataclass(frozen=True)
class VoiceConfig:
    """Keyword spotting (DESIGN.md, Voice). Thresholds: smaller = more permissive."""

    engine: VoiceEngine = "auto"  # auto: vosk when vosk_model is set, else pocketsphinx
    language: str = "en"  # which keywords table to use
    keywords: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=_default_keywords)
    debounce_s: float = within(1.0, 0, 60)  # hits of one event closer than this are one event
    min_conf: float = within(0.0, 0, 1)  # hits below this confidence are logged and dropped
    chunk_s: float = within(0.1, 0.005, 2)  # audio block fed to the engine (file or microphone)
    vosk_model: str = ""  # model directory; $LFD_VOSK_MODEL
    vosk_fillers: dict[str, tuple[str, ...]] = field(default_factory=_default_fillers)
    # a keyword partial stable this long ends the utterance
    vosk_partial_hold_s: float = within(0.1, 0, 10)
    enrollment: str = ""  # `voice enroll` file for engine "enrolled"
    # motion: keywords checked against the hand's slow-downs, a missing one completed; off
    fusion: Literal["motion", "off"] = "motion"  # "off": the words alone (DECISIONS.md)
    acknowledge: Literal["beep", "off"] = "off"  # beep: a short earcon per accepted event
    # per form or form(n), its n-th pronunciation; 0 = off (chosen on the grid's tuning part)
    pocketsphinx_thresholds: dict[str, float] = field(metadata=_range(0, 1), default_factory=lambda: {  # noqa: E501
        "grasp": 1e-10, "grasp(2)": 1e-10, "grasp(3)": 0.0, "grasp(4)": 0.0, "grasp(5)": 0.0,
        "release": 0.0, "release(2)": 0.01})
    pocketsphinx_pronunciations: dict[str, tuple[str, ...]] = field(  # beyond CMUdict's
        default_factory=lambda: {
            "grasp": ("G R AA S P", "B M AE S T", "D M AE S T", "D M AA S T"),  # see TOML
            "release": ("R IH L IY S",)})
    pocketsphinx_min_duration_s: float = within(0.34, 0, 10)  # shorter detections are look-alikes
    pocketsphinx_min_prob: float = within(0.82, 0, 1)  # kws posterior below this: dropped
    mic_latency_s: float = within(-1.0, -1, 10)  # input latency; < 0: the one PortAudio reports
    # blocks buffered between the audio callback and the spotter
    mic_queue: int = within(50, 1, 10000)


@dataclass(frozen=True)
class PathsConfig:
    data_dir: str = "~/.local/share/lfd-daemon"  # LFD_DATA_DIR
    runs_dir: str = "~/.local/share/lfd-daemon/runs"  # LFD_RUNS_DIR
    keep_sessions: int = within(50, 1, 1_000_000)  # `run` keeps the newest ones, at start
    max_runs_gb: float = above(20.0, 0, 1e6)  # and at most this much of them
    min_free_mb: float = within(500.0, 0, 1e7)  # `run` stops cleanly below this free space


@dataclass(frozen=True)
class Config:
    camera: CameraConfig = field(default_factory=CameraConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    teleop: TeleopConfig = field(default_factory=TeleopConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    rerun: RerunConfig = field(default_factory=RerunConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    skills: SkillsConfig = field(default_factory=SkillsConfig)
    synth: SynthConfig = field(default_factory=SynthConfig)
    voice: VoiceConfig = field(default_factory=VoiceConfig)


ENV_OVERRIDES = {"LFD_DATA_DIR": ("paths", "data_dir"), "LFD_RUNS_DIR": ("paths", "runs_dir"),
                 "LFD_VOSK_MODEL": ("voice", "vosk_model")}


def _check(key: str, value: Any, tp: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            valid = ", ".join(map(repr, choices))
            raise ConfigError(f"{key} = {value!r}: valid values are {valid}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _check(key, value, a)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0])
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key} = {value!r}: expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check(f"{key}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_check(f"{key}[{i}]", v, a) for i, (v, a) in pairs)
    if origin is dict:
        kt, vt = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table")
        return {_check(key, k, kt): _check(f"{key}.{k}", v, vt) for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key} = {value!r}: expected a number")
        if not math.isfinite(value):  # TOML allows nan and inf; no setting means them
            raise ConfigError(f"{key} = {value!r}: expected a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {value!r}: expected an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r}: expected a string")
        return value
    raise ConfigError(f"{key}: unsupported type {tp}")


def _build(cls: type, table: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if k not in names:
            kind = "section" if not prefix else "key"
            raise ConfigError(f"unknown {kind} '{key}': valid are {', '.join(names)}")
        tp = hints[k]
        if dataclasses.is_dataclass(tp):
            if not isinstance(v, dict):
                raise ConfigError(f"[{key}] must be a table")
            kwargs[k] = _build(tp, v, key)
        else:
            kwargs[k] = _check(key, v, tp)
    return cls(**kwargs)


def config_from_dict(data: dict[str, Any]) -> Config:
    cfg = _build(Config, data, "")
    _validate(cfg)
    return cfg


def _out_of_range(key: str, value: Any, rng: tuple[float, float, bool]) -> ConfigError | None:
    lo, hi, open_lo = rng
    values = (value.values() if isinstance(value, dict)
              else value if isinstance(value, tuple) else (value,))
    for v in values:
        if not ((lo < v if open_lo else lo <= v) and v <= hi):
            low = "(" if open_lo else "["
            return ConfigError(f"{key} = {value!r}: must be in {low}{lo:g}, {hi:g}]")
    return None


def field_range_error(cls: type, name: str, value: Any, key: str) -> ConfigError | None:
    """The error for `value` outside the range of field `name` of config class `cls` (None
    when inside, or when the field has no range): for numbers read from other files."""
    for f in dataclasses.fields(cls):
        if f.name == name and "range" in f.metadata:
            return _out_of_range(key, value, f.metadata["range"])
    return None


def check_ranges(section: Any, prefix: str) -> None:
    """ConfigError for the first field of a config section outside its metadata range."""
    for f in dataclasses.fields(section):
        rng = f.metadata.get("range")
        if rng is not None:
            err = _out_of_range(f"{prefix}.{f.name}", getattr(section, f.name), rng)
            if err is not None:
                raise err


MAX_TRANSLATION_M = 5.0  # the camera is in the robot's room


def check_robot(rc: RobotConfig) -> None:
    """The [robot] checks beyond ranges that need no model (the joint limits need one)."""
    check_ranges(rc, "robot")
    lo, hi = np.asarray(rc.workspace_min_m), np.asarray(rc.workspace_max_m)
    if not np.all(lo < hi):
        raise ConfigError(
            f"robot.workspace_min_m {lo.tolist()} must be below workspace_max_m {hi.tolist()}"
            " on every axis")
    if abs(float(np.linalg.norm(rc.gripper_down_quat_wxyz)) - 1.0) > 1e-3:
        raise ConfigError("robot.gripper_down_quat_wxyz must be a unit quaternion (w, x, y, z)")
    if len(rc.home_q) != 7:
        raise ConfigError(f"robot.home_q {list(rc.home_q)}: expected 7 joint angles")


def check_transform(value: Any, key: str) -> np.ndarray:
    """The rigid base←camera transform `value`, its translation in metres (else ConfigError)."""
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{key} must be a 4×4 matrix of finite numbers")
    R = T[:3, :3]
    if (not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0):
        raise ConfigError(f"{key} must be a rigid transform: a rotation (orthonormal, "
                          "det +1), a translation, last row 0 0 0 1")
    t = float(np.linalg.norm(T[:3, 3]))
    if t > MAX_TRANSLATION_M:
        hint = (f" (it looks like millimetres: {t / 1000:.3g} m if so)"
                if t / 1000 <= MAX_TRANSLATION_M else "")
        raise ConfigError(f"{key}: translation {t:.4g} m must be in [0, {MAX_TRANSLATION_M:g}] m"
                          + hint)
    return T


def _validate(cfg: Config) -> None:
    for f in dataclasses.fields(cfg):
        if f.name != "robot":
            check_ranges(getattr(cfg, f.name), f.name)
    check_robot(cfg.robot)
    if cfg.teleop.pinch_open_m <= cfg.teleop.pinch_closed_m:
        raise ConfigError(f"teleop.pinch_open_m {cfg.teleop.pinch_open_m} must be above "
                          f"teleop.pinch_closed_m {cfg.teleop.pinch_closed_m}")
    cam = cfg.camera
    if cam.intrinsics and (len(cam.intrinsics) != 4 or min(cam.intrinsics[:2]) <= 0
                           or len(cam.intrinsics_size) != 2):
        raise ConfigError("camera.intrinsics wants [fx, fy, cx, cy] (fx, fy > 0) and "
                          "camera.intrinsics_size [width, height]")
    if cam.distortion and len(cam.distortion) != 5:
        raise ConfigError("camera.distortion wants [k1, k2, p1, p2, k3]")
    check_transform(cfg.calibration.T_base_camera, "calibration.T_base_camera")
    if cfg.skills.n_samples < cfg.skills.min_samples:
        raise ConfigError("skills.n_samples must be at least skills.min_samples")
    if cfg.voice.language not in cfg.voice.keywords:
        raise ConfigError(f"voice.language = {cfg.voice.language!r}: no keywords for it in "
                          f"voice.keywords (valid: {', '.join(sorted(cfg.voice.keywords))})")
    if cfg.zenoh.retry_max_ms < cfg.zenoh.retry_init_ms:
        raise ConfigError("zenoh.retry_max_ms must be at least zenoh.retry_init_ms")


def load_config(path: str | os.PathLike[str] | None = None) -> Config:
    """Load the default config, then `path` (or $LFD_CONFIG) over it, then env overrides."""
    path = path or os.environ.get("LFD_CONFIG")
    data: dict[str, Any] = _read_toml(DEFAULT_CONFIG) if DEFAULT_CONFIG.exists() else {}
    if path:
        _merge(data, _read_toml(Path(path)))
    for env, (section, key) in ENV_OVERRIDES.items():
        if os.environ.get(env):
            data.setdefault(section, {})[key] = os.environ[env]
    return config_from_dict(data)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config file {path} is not valid TOML: {e}") from None
    except OSError as e:
        raise ConfigError(f"cannot read config file {path}: {e.strerror}") from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> None:
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v


def expand(path: str) -> Path:
    return Path(os.path.expandvars(os.path.expanduser(path)))
