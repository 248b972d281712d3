"""Frozen messages that cross stage boundaries. Times are float64 seconds on the run clock."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Literal

import numpy as np

ColorOrder = Literal["rgb", "bgr"]
DepthSource = Literal["depth", "other-landmarks", "monocular", "none"]
DEPTH_SOURCES: tuple[DepthSource, ...] = ("depth", "other-landmarks", "monocular", "none")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole colour intrinsics (pixels) and image size; distortion as OpenCV's k1,k2,p1,p2,k3."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Frame:
    """One colour frame, with depth (metres, float32, aligned to colour) when the source has it."""

    index: int
    t: float
    color: np.ndarray  # (H, W, 3) uint8
    color_order: ColorOrder
    depth: np.ndarray | None  # (H, W) float32 metres, 0 = no reading
    intrinsics: Intrinsics

    def rgb(self) -> np.ndarray:
        return self.color if self.color_order == "rgb" else self.color[..., ::-1]

    def bgr(self) -> np.ndarray:
        return self.color if self.color_order == "bgr" else self.color[..., ::-1]


@dataclass(frozen=True, eq=False)
class HandObservation:
    """What the hand tracker saw in one frame (NaN where missing)."""

    index: int
    t: float
    detected: bool
    px: np.ndarray  # (21, 2) pixel coordinates
    xyz: np.ndarray  # (21, 3) camera frame C, metres
    world: np.ndarray  # (21, 3) MediaPipe world landmarks, metres
    score: float
    handedness: int  # 0 left, 1 right, -1 unknown
    depth_source: DepthSource
    meas_std: np.ndarray  # (21,) per-landmark measurement std (m) for the filter


@dataclass(frozen=True, eq=False)
class HandState:
    """Kalman-filtered hand: all 21 landmarks and the tracked point, with velocity."""

    index: int
    t: float
    valid: bool
    pos: np.ndarray  # (3,) tracked point in C
    vel: np.ndarray  # (3,) m/s in C
    landmarks: np.ndarray  # (21, 3) filtered landmarks in C
    coasting: bool


class TargetKind(IntEnum):
    """`lfd/<robot>/target` kinds (DESIGN.md, Zenoh); the values are the wire's kind byte."""

    POSE = 1
    HOLD = 2
    GRIPPER = 3


@dataclass(frozen=True, eq=False)
class Target:
    """A robot target in the base frame W; encoded by `transport.codec` (little-endian v2).
    `stream`: its sender's id (u32, 0 unnamed); the robot follows one stream at a time."""

    seq: int
    t_sent: float
    kind: TargetKind
    position: np.ndarray  # (3,) m
    quat_wxyz: np.ndarray  # (4,)
    velocity: np.ndarray  # (3,) m/s
    gripper_width: float  # m; NaN = unchanged
    flags: int = 0
    stream: int = 0


@dataclass(frozen=True, eq=False)
class RobotState:
    """What the sim reports on `lfd/<robot>/state`; `last_seq` and `stream` echo the last
    target applied; `disarmed`: an operator stopped it, and it drops every target."""

    last_seq: int
    t: float
    q: np.ndarray  # (7,)
    dq: np.ndarray  # (7,)
    tau: np.ndarray  # (7,)
    ee_position: np.ndarray  # (3,)
    ee_quat_wxyz: np.ndarray  # (4,)
    gripper_width: float
    accepted: int
    rejected: int
    dropped: int
    stream: int = 0
    disarmed: bool = False


MTM_LABELS = ("reach", "grasp", "move", "position", "release")
MtmLabel = Literal["reach", "grasp", "move", "position", "release"]


@dataclass(frozen=True)
class VoiceEvent:
    """A keyword event on the run clock; `word` is the event name, `spoken` the form heard."""

    word: str
    t_start: float
    t_end: float
    t: float  # = t_start, the onset
    conf: float
    engine: str
    spoken: str = ""


@dataclass(frozen=True, eq=False)
class Segment:
    """One MTM motion. Discrete ones (grasp, release) have t_start == t_end and no samples.

    Continuous ones carry their samples in camera frame C: times, RTS-smoothed position and
    velocity, so skills learn from the same data the segmenter cut; and, once the session
    attached them (`session.learn`), the filtered hand orientation (wxyz) and angular velocity
    at those times, in C.
    """

    label: MtmLabel
    t_start: float
    t_end: float
    cycle: int = 0
    t_s: np.ndarray | None = None  # (N,)
    pos: np.ndarray | None = None  # (N, 3) m
    vel: np.ndarray | None = None  # (N, 3) m/s
    source: Literal["voice", "motion"] = "voice"  # grasp/release: heard, or completed by fusion
    flagged: bool = False  # grasp/release heard far from any slow-down of the hand
    quat: np.ndarray | None = None  # (N, 4) hand orientation in C, wxyz; None: not tracked
    angvel: np.ndarray | None = None  # (N, 3) rad/s in C

    @property
    def discrete(self) -> bool:
        return self.label in ("grasp", "release")


class NoticeKind(StrEnum):
    """Every kind of `Notice`, one spelling (the keys of a summary's `notices`)."""

    STALE_STATE = "stale_state"
    TRACK_LOST = "track_lost"
    UNKNOWN_WORD = "unknown_word"
    BAD_TIME = "bad_time"
    UNFINISHED_CYCLE = "unfinished_cycle"
    OUT_OF_ORDER = "out_of_order"
    DUPLICATE_GRASP = "duplicate_grasp"
    NO_TRACK = "no_track"
    RELEASE_WITHOUT_GRASP = "release_without_grasp"
    TRACK_GAP = "track_gap"
    TOO_FEW_SAMPLES = "too_few_samples"
    WINDOW_TRUNCATED = "window_truncated"
    MOTION_COMPLETED = "motion_completed"
    FAR_FROM_MOTION = "far_from_motion"
    UNHEARD_CYCLE = "unheard_cycle"
    SKILL_UPDATED = "skill_updated"
    SKILL_REJECTED = "skill_rejected"
    LIBRARY_SKIPPED = "library_skipped"
    LIBRARY_ABSORBED = "library_absorbed"
    LIBRARY_HELD = "library_held"
    LIBRARY_UNDONE = "library_undone"


@dataclass(frozen=True)
class Notice:
    """Something a stage reports without failing: out-of-order words, a lost track, a reject."""

    kind: NoticeKind
    t: float
    message: str
