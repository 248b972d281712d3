"""Binary codec for `<prefix>/<robot>/target` and `/state` (DESIGN.md, Zenoh), version 2.

Version 2 is version 1 with a stream id where v1 has its u32 reserved field (a target's
sender's, a state's that of the target it follows) and, in a state, a flags byte after the
version (bit 0: disarmed). Version 1 messages still decode, with stream 0 and no flags (v1
requires those bytes zero).

Little-endian, fixed size, no framing: a Zenoh sample is one message. The same validators run
before encoding and after decoding, so a sender can never put on the wire what the receiver
would reject. The bounds here are protocol bounds, true for any robot; the workspace, speed
and joint limits belong to the robot's safety layer.

Pure: stdlib struct + numpy + lfd_daemon.messages only.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from lfd_daemon.errors import ProtocolError
from lfd_daemon.messages import RobotState, Target, TargetKind

VERSION = 2
VERSIONS = (1, 2)  # what decodes

# u8 version, u8 kind, u16 flags, u32 stream (v1: reserved, 0), u64 seq, f64 t_sent,
# f64 position[3], f64 quat_wxyz[4], f64 velocity[3], f64 gripper width
_TARGET = struct.Struct("<BBHIQd3d4d3dd")
TARGET_SIZE = _TARGET.size  # 112

# u8 version, u8 flags (v1: reserved, 0), 6 reserved bytes, u64 last seq, f64 t, f64 q[7]
# dq[7] tau[7] ee_pos[3] ee_quat[4] gripper, u32 accepted rejected dropped stream (v1: 0)
_STATE_HEAD = struct.Struct("<BB6xQ")
_N_STATE_F64 = 1 + 7 + 7 + 7 + 3 + 4 + 1
_STATE_TAIL = struct.Struct("<4I")
_STATE_F64_OFFSET = _STATE_HEAD.size
_STATE_TAIL_OFFSET = _STATE_F64_OFFSET + 8 * _N_STATE_F64
STATE_SIZE = _STATE_TAIL_OFFSET + _STATE_TAIL.size  # 272
_STATE = struct.Struct(f"<BB6xQ{_N_STATE_F64}d4I")
STATE_DISARMED = 0x01

KINDS = frozenset(TargetKind)
KNOWN_FLAGS = 0  # v1 and v2 define no flag bits; a set bit means a newer or corrupt sender

MAX_ABS_POSITION_M = 10.0  # nothing a tabletop arm reaches; beyond it a value is garbage
MAX_ABS_VELOCITY_MPS = 10.0
MAX_GRIPPER_WIDTH_M = 1.0
MAX_ABS_T_S = 1e12  # ~31,000 years: catches garbage doubles, allows any sane clock
QUAT_NORM_TOL = 1e-3  # |‖q‖ − 1|; float32-rounded unit quaternions pass
MAX_SEQ = 2**64 - 1
MAX_COUNT = 2**32 - 1
MAX_STREAM = 2**32 - 1


def validate_target(t: Target) -> None:
    """Raise ProtocolError(reason) unless `t` is a well-formed target."""
    if not _is_uint(t.stream, MAX_STREAM):
        raise ProtocolError(f"target: stream {t.stream!r} not a u32")
    _check_target_fields(
        t.kind, t.flags, t.seq, t.t_sent, _vec(t.position, 3, "position"),
        _vec(t.quat_wxyz, 4, "quaternion"), _vec(t.velocity, 3, "velocity"), t.gripper_width,
    )


def encode_target(t: Target) -> bytes:
    validate_target(t)
    return _TARGET.pack(
        VERSION, t.kind, t.flags, t.stream, t.seq, t.t_sent, *_vec(t.position, 3, "position"),
        *_vec(t.quat_wxyz, 4, "quaternion"), *_vec(t.velocity, 3, "velocity"), t.gripper_width,
    )


def decode_target(buf: bytes | bytearray | memoryview) -> Target:
    """Bytes → validated Target; anything else raises ProtocolError with the reason."""
    if len(buf) != TARGET_SIZE:
        raise ProtocolError(f"target: wrong size {len(buf)} bytes, expected {TARGET_SIZE}")
    v = _TARGET.unpack(buf)
    if v[0] not in VERSIONS:
        raise ProtocolError(f"target: wrong version {v[0]}, expected one of {VERSIONS}")
    if v[0] == 1 and v[3] != 0:
        raise ProtocolError("target: reserved bytes not zero")
    pos, quat, vel = v[6:9], v[9:13], v[13:16]
    _check_target_fields(v[1], v[2], v[4], v[5], pos, quat, vel, v[16])
    return Target(
        seq=v[4], t_sent=v[5], kind=TargetKind(v[1]), position=np.array(pos),
        quat_wxyz=np.array(quat), velocity=np.array(vel), gripper_width=v[16], flags=v[2],
        stream=v[3],
    )


def encode_state(s: RobotState) -> bytes:
    f64 = _state_f64(s)
    counts = (s.accepted, s.rejected, s.dropped)
    _check_state_values(f64, s.last_seq, counts)
    if not _is_uint(s.stream, MAX_STREAM):
        raise ProtocolError(f"state: stream {s.stream!r} not a u32")
    flags = STATE_DISARMED if s.disarmed else 0
    return _STATE.pack(VERSION, flags, s.last_seq, *f64.tolist(), *counts, s.stream)


def decode_state(buf: bytes | bytearray | memoryview) -> RobotState:
    """Bytes → validated RobotState; anything else raises ProtocolError with the reason."""
    if len(buf) != STATE_SIZE:
        raise ProtocolError(f"state: wrong size {len(buf)} bytes, expected {STATE_SIZE}")
    version, flags, last_seq = _STATE_HEAD.unpack_from(buf)
    if version not in VERSIONS:
        raise ProtocolError(f"state: wrong version {version}, expected one of {VERSIONS}")
    if any(bytes(buf[2:8])) or (version == 1 and flags):
        raise ProtocolError("state: reserved bytes not zero")
    if flags & ~STATE_DISARMED:
        raise ProtocolError(f"state: unknown flags {flags:#04x}")
    f64 = np.frombuffer(buf, "<f8", _N_STATE_F64, _STATE_F64_OFFSET).astype(np.float64)
    accepted, rejected, dropped, stream = _STATE_TAIL.unpack_from(buf, _STATE_TAIL_OFFSET)
    if version == 1 and stream != 0:
        raise ProtocolError("state: reserved bytes not zero")
    _check_state_values(f64, last_seq, (accepted, rejected, dropped))
    return RobotState(
        last_seq=last_seq, t=float(f64[0]), q=f64[1:8], dq=f64[8:15], tau=f64[15:22],
        ee_position=f64[22:25], ee_quat_wxyz=f64[25:29], gripper_width=float(f64[29]),
        accepted=accepted, rejected=rejected, dropped=dropped, stream=stream,
        disarmed=bool(flags & STATE_DISARMED),
    )


def _check_target_fields(
    kind: int, flags: int, seq: int, t_sent: float, pos, quat, vel, width: float
) -> None:
    if kind not in KINDS:
        raise ProtocolError(f"target: unknown kind {kind}")
    if not _is_uint(flags, 0xFFFF) or int(flags) & ~KNOWN_FLAGS:
        raise ProtocolError(f"target: unknown flags {flags!r}")
    if not _is_uint(seq, MAX_SEQ):
        raise ProtocolError(f"target: seq {seq!r} not a u64")
    if not (math.isfinite(t_sent) and abs(t_sent) <= MAX_ABS_T_S):
        raise ProtocolError(f"target: t_sent {t_sent!r} not a finite time")
    if not all(map(math.isfinite, (*pos, *quat, *vel))):
        raise ProtocolError("target: NaN or inf in position, quaternion or velocity")
    if max(map(abs, pos)) > MAX_ABS_POSITION_M:
        raise ProtocolError(f"target: |position| beyond {MAX_ABS_POSITION_M} m")
    if max(map(abs, vel)) > MAX_ABS_VELOCITY_MPS:
        raise ProtocolError(f"target: |velocity| beyond {MAX_ABS_VELOCITY_MPS} m/s")
    # max() first: squaring a huge component overflows to inf, which the comparison then rejects
    norm = math.sqrt(sum(c * c for c in quat)) if max(map(abs, quat)) < 1e6 else math.inf
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ProtocolError(f"target: quaternion norm {norm:.6g}, expected 1")
    if not math.isnan(width) and not 0.0 <= width <= MAX_GRIPPER_WIDTH_M:
        raise ProtocolError(f"target: gripper width {width!r} outside [0, {MAX_GRIPPER_WIDTH_M}] m")


def _state_f64(s: RobotState) -> np.ndarray:
    parts = (
        np.array([s.t], dtype=np.float64), _vec(s.q, 7, "q"), _vec(s.dq, 7, "dq"),
        _vec(s.tau, 7, "tau"), _vec(s.ee_position, 3, "ee_position"),
        _vec(s.ee_quat_wxyz, 4, "ee_quat_wxyz"), np.array([s.gripper_width], dtype=np.float64),
    )
    return np.concatenate(parts)


def _check_state_values(f64: np.ndarray, last_seq: int, counts: tuple[int, int, int]) -> None:
    if not np.all(np.isfinite(f64)):
        raise ProtocolError("state: NaN or inf")
    if not _is_uint(last_seq, MAX_SEQ):
        raise ProtocolError(f"state: last_seq {last_seq!r} not a u64")
    if not all(_is_uint(c, MAX_COUNT) for c in counts):
        raise ProtocolError(f"state: counters {counts!r} not u32")


def _is_uint(x: object, top: int) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool) and 0 <= x <= top


def _vec(a, n: int, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=np.float64)
    if v.shape != (n,):
        raise ProtocolError(f"{name}: shape {v.shape}, expected ({n},)")
    return v
