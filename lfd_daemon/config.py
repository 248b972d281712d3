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

TrackedPoint = Literal["index_tip", "pinch", "palm", "wrist"]


@dataclass(frozen=True)
class CameraConfig:
    hfov_deg: float = 60.0  # webcam/video field of view when no intrinsics are given
    fps: float = 30.0  # image folders without timestamps
    max_depth_m: float = 1.0  # the source paper's clip distance
    width: int = 640
    height: int = 480
    intrinsics: tuple[float, ...] = ()  # fx, fy, cx, cy (px) from `calibrate`, else from the FOV
    intrinsics_size: tuple[int, ...] = ()  # width, height the intrinsics were measured at
    distortion: tuple[float, ...] = ()  # k1, k2, p1, p2, k3 (OpenCV) from `calibrate`


@dataclass(frozen=True)
class TrackingConfig:
    point: TrackedPoint = "index_tip"
    max_num_hands: int = 2
    model_complexity: int = 1
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    hand_size_m: float = 0.085  # wrist → middle MCP of an adult hand, for monocular depth
    hand_photo: str = ""  # a close-up of the user's open hand: its proportions, for monocular depth
    depth_band_m: float = 0.03  # keep pixels within ± this of the hand's median depth
    depth_percentile: float = 20.0
    tip_fraction: float = 0.25  # sample the tip a quarter of the way from TIP to DIP
    outlier_m: float = 0.05  # a landmark depth this far from the hand's is not used


@dataclass(frozen=True)
class KalmanConfig:
    accel_std: float = 8.0  # m/s², white-acceleration process noise
    meas_std_m: float = 0.004  # depth measurement std at 1 m (grows with z²)
    px_std_m: float = 0.002  # lateral std from pixel noise at 1 m
    monocular_std_m: float = 0.03  # monocular depth std
    other_landmarks_std_m: float = 0.012
    gate_chi2: float = 16.27  # χ²(3) at p = 0.001
    max_coast_s: float = 0.3  # predict-only this long without a detection, then lose the track
    init_vel_std_mps: float = 1.0  # velocity std of a new track (it starts at rest)
    reinit_frames: int = 3  # a landmark gated out this many frames in a row restarts there
    reinit_s: float = 0.15  # ... or gated out for this long


@dataclass(frozen=True)
class SegmentationConfig:
    smooth_accel_std: float = 1.5  # m/s², RTS smoother's white-acceleration noise
    smooth_meas_std_m: float = 0.005  # std the smoother gives each filtered position (hand jitter)
    prominence_frac: float = 0.3  # move/position split: peak prominence ≥ this × window peak
    min_samples: int = 3  # tracked samples a continuous segment needs
    max_gap_s: float = 1.0  # a longer track gap inside grasp→release drops move and position
    max_window_s: float = 120.0  # state history kept; a longer segment keeps its last part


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
    depth_hz: float = 5.0
    image_hz: float = 15.0
    jpeg_quality: int = 75


@dataclass(frozen=True)
class ZenohConfig:
    prefix: str = "lfd"  # first key chunk(s) of every key (DESIGN.md, Zenoh)
    robot: str = "panda"  # one key chunk: lfd/<robot>/target
    listen: str = "tcp/127.0.0.1:7447"  # where the sim listens
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)  # where every other node connects
    retry_init_ms: int = 100  # connect retry period, doubling up to retry_max_ms
    retry_max_ms: int = 500
    state_hz: float = 250.0  # sim → lfd/<robot>/state (plus one right after a new target)
    health_hz: float = 1.0  # sim → lfd/health/sim (rates, real-time factor, counters)
    config_file: str = ""  # optional zenoh JSON5 (router mode, TLS, access control) as the base


@dataclass(frozen=True)
class RobotConfig:
    """The simulated Panda's 1 kHz loop: impedance gains, target safety, scene defaults."""

    stiffness_trans_npm: float = 1500.0  # K_t, N/m (DESIGN.md starting point)
    stiffness_rot_nmprad: float = 150.0  # K_r, Nm/rad
    nullspace_stiffness_nmprad: float = 10.0  # posture spring towards home_q, in the null space
    max_task_inertia: float = 200.0  # cap on Λ's eigenvalues (kg, kg·m²) near singularities
    lambda_refresh_steps: int = 4  # refresh Λ, sqrtm(Λ) and the null-space projector at 250 Hz
    torque_rate_nm_per_s: float = 1000.0  # 1 Nm per ms on the torque excluding gravity
    joint_limit_margin_rad: float = 0.15  # a repulsive spring acts within this of a joint limit
    joint_limit_stiffness_nmprad: float = 1000.0
    joint_limit_damping_nmsprad: float = 10.0
    max_error_trans_m: float = 0.05  # the pose error is saturated: an unreachable reference
    max_error_rot_rad: float = 0.5  # pulls with at most K·this, not into a joint limit
    max_feedforward_force_n: float = 60.0  # saturation of Λ·(a_ref − J̇·q̇): ~3× what a path
    max_feedforward_torque_nm: float = 6.0  # at the speed limits needs
    singular_inertia: float = 50.0  # kg: along directions of Λ heavier than this (near a
    # singularity) the damping design uses this much and the feed-forward fades out (gone at 2×)
    max_speed_mps: float = 1.0  # reference limits, well below Franka's 1.7 m/s,
    max_accel_mps2: float = 4.0  # 13 m/s²,
    max_jerk_mps3: float = 1000.0  # 6500 m/s³
    max_angular_speed_radps: float = 1.0  # and 2.5 rad/s
    brake_accel_fraction: float = 0.9  # deadman/hold brake the reference at this × max_accel:
    # the arm lags at the onset (torque-rate limit) and then brakes up to ~9 % harder
    # the base-frame box the TCP reference stays in: all of it reachable gripper down with
    # 0.15 rad to spare at every joint (the arm's reach, not the table's, bounds it)
    workspace_min_m: tuple[float, float, float] = (0.3, -0.35, 0.015)
    workspace_max_m: tuple[float, float, float] = (0.6, 0.35, 0.5)
    workspace_reject_m: float = 0.1  # targets farther than this outside the box are rejected
    max_target_speed_mps: float = 3.0  # a target velocity above this is rejected
    deadman_s: float = 0.2  # no valid pose target this long → decelerate, then hold
    max_target_age_s: float = 0.1  # received longer ago than this (sim clock) → dropped
    target_period_s: float = 1.0 / 30.0  # first guess of the target period, then measured
    gripper_speed_mps: float = 0.1  # width command rate limit
    gripper_max_width_m: float = 0.08
    home_q: tuple[float, ...] = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
    gripper_down_quat_wxyz: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)
    object_pos_m: tuple[float, float, float] = (0.5, 0.0, 0.02)  # reset's default, on the table


@dataclass(frozen=True)
class SkillsConfig:
    """DMP learning (DESIGN.md, Skills): weights per skill, statistics in a canonical frame."""

    n_weights: int = 50  # Gaussians per dimension, evenly spaced in time
    n_samples: int = 200  # every segment is resampled onto this many samples
    alpha_y: float = 25.0  # D of the transformation system; K = alpha_y * beta_y
    beta_y: float = 6.25  # alpha_y / 4: critically damped
    ridge: float = 1e-6  # added once to the accumulated Phi^T Phi
    dt_s: float = 0.001  # rollout step
    min_duration_s: float = 0.25  # shorter segments are rejected
    min_samples: int = 8  # segments with fewer samples are rejected


@dataclass(frozen=True)
class SynthConfig:
    width: int = 424
    height: int = 240
    fps: float = 15.0
    hfov_deg: float = 69.4  # a D435-class colour camera
    distance_m: float = 0.65  # the hand's typical depth; it varies ± 8 cm about this
    cycles: int = 1  # pick-and-place cycles
    depth_noise_mm: float = 2.5  # σ(z) = this × z² (z in m)
    dropout_s: float = 0.3  # fingertip depth missing while the hand stays visible
    misregistration_s: float = 0.4  # depth shifted against colour ...
    misregistration_px: tuple[float, float] = (20.0, 30.0)  # ... by this many pixels
    no_hand_s: float = 0.15  # no hand in the image
    snr_db: float = 20.0  # speech over room noise


VoiceEngine = Literal["auto", "vosk", "pocketsphinx", "enrolled", "transcript"]


def _default_keywords() -> dict[str, dict[str, tuple[str, ...]]]:
    return {"en": {"grasp": ("grasp",), "release": ("release",)},
            "ko": {"grasp": ("잡아",), "release": ("놓아",)}}


def _default_fillers() -> dict[str, tuple[str, ...]]:
    return {"en": ("the", "a", "and", "it", "now", "okay", "this", "that", "here", "there"),
            "ko": ("네", "아니", "사람", "학교", "그래", "지금", "여기", "이거", "오늘", "시간")}


@dataclass(frozen=True)
class VoiceConfig:
    """Keyword spotting (DESIGN.md, Voice). Thresholds: smaller = more permissive."""

    engine: VoiceEngine = "auto"  # auto: vosk when vosk_model is set, else pocketsphinx
    language: str = "en"  # which keywords table to use
    keywords: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=_default_keywords)
    debounce_s: float = 1.0  # hits of one event closer than this are one event
    min_conf: float = 0.0  # hits below this confidence are logged and dropped
    chunk_s: float = 0.1  # audio block fed to the engine (file or microphone)
    vosk_model: str = ""  # model directory; $LFD_VOSK_MODEL
    vosk_fillers: dict[str, tuple[str, ...]] = field(default_factory=_default_fillers)
    vosk_partial_hold_s: float = 0.1  # a keyword partial stable this long ends the utterance
    enrollment: str = ""  # `voice enroll` file for engine "enrolled"
    # per form or form(n), its n-th pronunciation; 0 = off (chosen on the grid's tuning part)
    pocketsphinx_thresholds: dict[str, float] = field(default_factory=lambda: {
        "grasp": 1e-10, "grasp(2)": 1e-10, "grasp(3)": 0.0, "grasp(4)": 0.0, "grasp(5)": 0.0,
        "release": 0.0, "release(2)": 0.01})
    pocketsphinx_pronunciations: dict[str, tuple[str, ...]] = field(  # beyond CMUdict's
        default_factory=lambda: {
            "grasp": ("G R AA S P", "B M AE S T", "D M AE S T", "D M AA S T"),  # see TOML
            "release": ("R IH L IY S",)})
    pocketsphinx_min_duration_s: float = 0.34  # shorter detections are look-alikes
    pocketsphinx_min_prob: float = 0.82  # kws posterior below this: dropped
    mic_latency_s: float = -1.0  # input latency; < 0: the one PortAudio reports
    mic_queue: int = 50  # blocks buffered between the audio callback and the spotter


@dataclass(frozen=True)
class PathsConfig:
    data_dir: str = "~/.local/share/lfd-daemon"  # LFD_DATA_DIR
    runs_dir: str = "~/.local/share/lfd-daemon/runs"  # LFD_RUNS_DIR


@dataclass(frozen=True)
class Config:
    camera: CameraConfig = field(default_factory=CameraConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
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


# (section, key): (low, high, low inclusive); values outside are refused before anything opens
_RANGES: dict[tuple[str, str], tuple[float, float, bool]] = {
    **{("camera", k): (0.0, math.inf, False) for k in ("hfov_deg", "fps", "max_depth_m")},
    ("camera", "width"): (1, math.inf, True), ("camera", "height"): (1, math.inf, True),
    ("tracking", "model_complexity"): (0, 1, True),
    ("tracking", "min_detection_confidence"): (0.0, 1.0, True),
    ("tracking", "min_tracking_confidence"): (0.0, 1.0, True),
    **{("tracking", k): (0.0, math.inf, False)
       for k in ("hand_size_m", "depth_band_m", "outlier_m")},
    ("tracking", "depth_percentile"): (0.0, 100.0, True),
    ("tracking", "tip_fraction"): (0.0, 1.0, True),
    **{("kalman", k): (0.0, math.inf, False)
       for k in ("accel_std", "meas_std_m", "other_landmarks_std_m", "gate_chi2", "max_coast_s",
                 "init_vel_std_mps", "reinit_s")},
    **{("segmentation", k): (0.0, math.inf, False)
       for k in ("smooth_accel_std", "smooth_meas_std_m", "max_gap_s", "max_window_s")},
    ("skills", "n_weights"): (2, math.inf, True),
    **{("skills", k): (0.0, math.inf, False)
       for k in ("alpha_y", "beta_y", "dt_s", "min_duration_s")},
    ("skills", "ridge"): (0.0, math.inf, True),
    ("rerun", "jpeg_quality"): (1, 100, True),
    **{("rerun", k): (0.0, math.inf, False) for k in ("depth_hz", "image_hz")},
    **{("zenoh", k): (0.0, math.inf, False) for k in ("state_hz", "health_hz")},
    **{("voice", k): (0.0, math.inf, False) for k in ("debounce_s", "chunk_s")},
}


def _validate(cfg: Config) -> None:
    for (section, key), (lo, hi, closed) in _RANGES.items():
        value = getattr(getattr(cfg, section), key)
        if not ((lo <= value if closed else lo < value) and value <= hi):
            low = f"[{lo:g}" if closed else f"({lo:g}"
            raise ConfigError(f"{section}.{key} = {value!r}: must be in {low}, {hi:g}]")
    cam = cfg.camera
    if cam.intrinsics and (len(cam.intrinsics) != 4 or min(cam.intrinsics[:2]) <= 0
                           or len(cam.intrinsics_size) != 2 or min(cam.intrinsics_size) < 1):
        raise ConfigError("camera.intrinsics wants [fx, fy, cx, cy] (fx, fy > 0) and "
                          "camera.intrinsics_size [width, height]")
    if cam.distortion and len(cam.distortion) != 5:
        raise ConfigError("camera.distortion wants [k1, k2, p1, p2, k3]")
    T = np.asarray(cfg.calibration.T_base_camera, dtype=float)
    if T.shape != (4, 4):
        raise ConfigError("calibration.T_base_camera must be a 4×4 matrix")
    R = T[:3, :3]
    if (not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0):
        raise ConfigError("calibration.T_base_camera must be a rigid transform: a rotation "
                          "(orthonormal, det +1), a translation, last row 0 0 0 1")
    if cfg.skills.n_samples < cfg.skills.min_samples:
        raise ConfigError("skills.n_samples must be at least skills.min_samples")
    if not 1 <= cfg.tracking.max_num_hands <= 4:
        raise ConfigError("tracking.max_num_hands must be 1..4")
    if cfg.kalman.reinit_frames < 1:
        raise ConfigError("kalman.reinit_frames must be at least 1")
    if not 0.0 < cfg.segmentation.prominence_frac <= 1.0:
        raise ConfigError("segmentation.prominence_frac must be in (0, 1]")
    if cfg.segmentation.min_samples < 3:
        raise ConfigError("segmentation.min_samples must be at least 3 (move and position "
                          "share the split sample)")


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
