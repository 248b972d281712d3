"""Typed contracts between the session and everything that reads it: the run summary, the
daemon's health, the events it publishes. Frozen dataclasses, written as JSON by `to_json`
and read back (checked) by `from_json`, so no reader digs in a dict by string keys.

Pure: no I/O, no devices.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")


class EventKind(enum.StrEnum):
    """`<prefix>/events/<kind>`: the last key segment of each event the daemon publishes."""

    VOICE = "voice"
    SEGMENT = "segment"
    SKILL = "skill"


class EndedBy(enum.StrEnum):
    END_OF_SOURCE = "end of source"
    SIGNAL = "signal"
    ERROR = "error"
    LOW_DISK = "low disk space"
    KILLED = "killed (recovered)"


@dataclass(frozen=True)
class LatencyStats:
    p50_ms: float
    p99_ms: float


@dataclass(frozen=True)
class SkillFigures:
    demonstrations: int
    reproduction_rmse_m: float | None


@dataclass(frozen=True)
class TipDepth:
    min: float
    max: float
    median: float


@dataclass(frozen=True)
class Accuracy:
    """The filtered tip against a synthetic recording's ground truth (None: no valid frame)."""

    median_mm: float | None
    p95_mm: float | None
    valid_in_view: float


@dataclass(frozen=True)
class LinkFigures:
    """The robot link: states arriving now; losses (no state for 0.5 s) and their time; the
    stretches in which the robot followed another stream of targets than ours, and their
    time."""

    up: bool
    lost: int
    without_states_s: float
    last_gap_s: float | None
    other_stream: int = 0
    other_stream_s: float = 0.0


@dataclass(frozen=True)
class TeleopFigures:
    targets_sent: int
    frames_without_track: int
    robot_states: int
    robot_last_seq: int | None
    robot_rejected: int | None
    robot_link: LinkFigures
    tilt_clamped: int  # teleop frames whose gripper orientation was clamped to the tilt limit


@dataclass(frozen=True)
class Summary:
    """`summary.json` of one run, `process` or `run`."""

    session: str
    source: str
    mode: str
    ended_by: EndedBy
    frames: int
    frames_read: int
    detection_rate: float
    valid_rate: float
    depth_sources: dict[str, int]
    tracked_point: str
    tip_depth_m: TipDepth | None
    voice_events: int
    segments: dict[str, int]
    skills: dict[str, SkillFigures]
    notices: dict[str, int]
    latency: dict[str, LatencyStats]
    drops: int
    rerun_frames_dropped: int
    wall_s: float
    teleop: TeleopFigures | None = None
    accuracy: Accuracy | None = None


@dataclass(frozen=True)
class Health:
    """`<prefix>/health/daemon`, put about once a second while the daemon runs."""

    node: str
    mode: str
    session: str
    uptime_s: float
    frames: int
    frames_dropped: int
    voice_events: int
    targets_sent: int
    hands_p50_ms: float | None
    frame_age_p50_ms: float | None
    segments: int
    skills: dict[str, int]
    robot: TeleopFigures | None
    queries_answered: int = 0  # `<prefix>/skills/*` queries (the node fills these in)
    queries_rejected: int = 0


@dataclass(frozen=True)
class ExecuteSummary:
    """`summary.json` of `execute`: the learned task reproduced at a new pick and place."""

    skills: str
    pick: list[float]
    place: list[float]
    fast: bool
    duration_s: float
    gripper_close_position: list[float] | None
    gripper_open_position: list[float] | None
    close_error_m: float | None  # None: the gripper never closed
    open_error_m: float | None
    object_final_position: list[float]
    object_error_m: float
    tracking_error_rms_m: float
    pick_yaw_deg: float = 0.0  # the object's yaw at the pick, as given
    place_yaw_deg: float = 0.0  # its yaw at the place: given, or the pick's plus the learned turn
    object_final_yaw_deg: float | None = None  # None: the robot reports no object orientation
    object_yaw_error_deg: float | None = None  # mod 180° (the box's symmetry)


@dataclass(frozen=True)
class RecordSummary:
    """What `record` captured."""

    path: str
    frames: int
    fps: float
    has_depth: bool
    duration_s: float
    wall_s: float
    audio_s: float | None
    audio_offset_s: float
    dropped_audio_blocks: int


@dataclass(frozen=True)
class SkillEvent:
    """`events/skill`: a skill absorbed another demonstration."""

    name: str
    count: int


def to_json(obj: Any) -> Any:
    """A contract (nested dataclasses, enums, dicts, lists) as plain JSON values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, dict):
        return {str(k): to_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_json(v) for v in obj]
    return obj


def from_json(cls: type[T], data: Any) -> T:
    """`data` (parsed JSON) as a `cls`; ValueError naming the field when it does not fit."""
    return _decode(cls, data, cls.__name__)


def _decode(tp: Any, v: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if v is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _decode(inner, v, where)
    if origin is list:
        (it,) = typing.get_args(tp)
        if not isinstance(v, list):
            raise ValueError(f"{where}: expected a list, got {type(v).__name__}")
        return [_decode(it, x, f"{where}[{i}]") for i, x in enumerate(v)]
    if origin is dict:
        kt, vt = typing.get_args(tp)
        if not isinstance(v, dict):
            raise ValueError(f"{where}: expected an object, got {type(v).__name__}")
        return {_decode(kt, k, where): _decode(vt, x, f"{where}.{k}") for k, x in v.items()}
    if dataclasses.is_dataclass(tp):
        if not isinstance(v, dict):
            raise ValueError(f"{where}: expected an object, got {type(v).__name__}")
        hints = typing.get_type_hints(tp)
        names = {f.name for f in dataclasses.fields(tp)}
        if unknown := set(v) - names:
            raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
        return tp(**{k: _decode(hints[k], x, f"{where}.{k}") for k, x in v.items()})
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(v)
        except ValueError:
            raise ValueError(f"{where}: {v!r} is not a {tp.__name__}") from None
    if tp is float and isinstance(v, int | float) and not isinstance(v, bool):
        return float(v)
    if tp in (int, str, bool) and type(v) is tp:
        return v
    raise ValueError(f"{where}: expected {getattr(tp, '__name__', tp)}, got {v!r}")
