"""The v1 target/state codec: exact layout, round trips, and one validator for both sides."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd_daemon.errors import ProtocolError
from lfd_daemon.messages import RobotState, Target, TargetKind
from lfd_daemon.transport import codec

finite = st.floats(-5.0, 5.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
u64 = st.integers(0, 2**64 - 1)
u32 = st.integers(0, 2**32 - 1)


@st.composite
def unit_quats(draw) -> np.ndarray:
    q = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 4)))
    n = np.linalg.norm(q)
    return q / n if n > 1e-3 else np.array([1.0, 0.0, 0.0, 0.0])


@st.composite
def targets(draw) -> Target:
    return Target(
        seq=draw(u64), t_sent=draw(st.floats(-1e9, 1e9, allow_nan=False)),
        kind=draw(st.sampled_from([TargetKind.POSE, TargetKind.HOLD, TargetKind.GRIPPER])),
        position=np.array(draw(vec3)), quat_wxyz=draw(unit_quats()),
        velocity=np.array(draw(vec3)),
        gripper_width=draw(st.one_of(st.just(math.nan), st.floats(0.0, 0.08))),
    )


@st.composite
def states(draw) -> RobotState:
    arr = lambda n: np.array(draw(st.lists(finite, min_size=n, max_size=n)))  # noqa: E731
    return RobotState(
        last_seq=draw(u64), t=draw(st.floats(0, 1e9)), q=arr(7), dq=arr(7), tau=arr(7),
        ee_position=arr(3), ee_quat_wxyz=draw(unit_quats()), gripper_width=draw(finite),
        accepted=draw(u32), rejected=draw(u32), dropped=draw(u32),
    )


def _target(**kw) -> Target:
    base = dict(
        seq=7, t_sent=12.5, kind=TargetKind.POSE, position=np.array([0.5, 0.0, 0.3]),
        quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]), velocity=np.zeros(3), gripper_width=math.nan,
    )
    return Target(**{**base, **kw})


@settings(max_examples=300, deadline=None)
@given(targets())
def test_target_round_trip(t: Target) -> None:
    buf = codec.encode_target(t)
    assert len(buf) == codec.TARGET_SIZE == 112
    back = codec.decode_target(buf)
    assert (back.seq, back.kind, back.flags, back.t_sent) == (t.seq, t.kind, t.flags, t.t_sent)
    np.testing.assert_array_equal(back.position, t.position)
    np.testing.assert_array_equal(back.quat_wxyz, t.quat_wxyz)
    np.testing.assert_array_equal(back.velocity, t.velocity)
    assert back.gripper_width == t.gripper_width or (
        math.isnan(back.gripper_width) and math.isnan(t.gripper_width)
    )
    assert codec.encode_target(back) == buf


@settings(max_examples=300, deadline=None)
@given(states())
def test_state_round_trip(s: RobotState) -> None:
    buf = codec.encode_state(s)
    assert len(buf) == codec.STATE_SIZE == 272
    back = codec.decode_state(buf)
    for name in ("q", "dq", "tau", "ee_position", "ee_quat_wxyz"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    got = (back.last_seq, back.t, back.gripper_width, back.accepted, back.rejected, back.dropped)
    assert got == (s.last_seq, s.t, s.gripper_width, s.accepted, s.rejected, s.dropped)
    assert codec.encode_state(back) == buf


def test_target_layout_is_design_md_byte_for_byte() -> None:
    t = _target(seq=0x0102030405060708, gripper_width=0.04, velocity=np.array([0.1, -0.2, 0.3]))
    buf = codec.encode_target(t)
    assert buf[0] == 2 and buf[1] == TargetKind.POSE
    assert buf[2:8] == b"\0" * 6  # flags, stream 0
    assert struct.unpack_from("<Q", buf, 8)[0] == 0x0102030405060708
    assert buf[8] == 0x08  # little-endian
    f = struct.unpack_from("<12d", buf, 16)
    assert f[0] == 12.5 and f[1:4] == (0.5, 0.0, 0.3) and f[4:8] == (0.0, 1.0, 0.0, 0.0)
    assert f[8:11] == (0.1, -0.2, 0.3) and f[11] == 0.04


def test_state_layout_is_design_md_byte_for_byte() -> None:
    s = RobotState(
        last_seq=99, t=1.5, q=np.arange(7.0), dq=np.arange(7.0) + 10, tau=np.arange(7.0) + 20,
        ee_position=np.array([0.4, 0.1, 0.2]), ee_quat_wxyz=np.array([1.0, 0, 0, 0]),
        gripper_width=0.03, accepted=5, rejected=6, dropped=7, stream=8,
    )
    buf = codec.encode_state(s)
    assert buf[0] == 2 and buf[1:8] == b"\0" * 7
    assert struct.unpack_from("<Q", buf, 8)[0] == 99
    f = struct.unpack_from("<30d", buf, 16)
    assert f[0] == 1.5 and f[1:8] == tuple(range(7)) and f[22:25] == (0.4, 0.1, 0.2)
    assert f[29] == 0.03
    assert struct.unpack_from("<4I", buf, 16 + 30 * 8) == (5, 6, 7, 8)


BAD_TARGETS = [
    ("unknown kind", dict(kind=9)),
    ("unknown flags", dict(flags=1)),
    ("NaN or inf", dict(position=np.array([0.5, math.nan, 0.3]))),
    ("NaN or inf", dict(velocity=np.array([math.inf, 0.0, 0.0]))),
    ("NaN or inf", dict(quat_wxyz=np.array([math.nan, 1.0, 0.0, 0.0]))),
    (r"\|position\| beyond", dict(position=np.array([1e6, 0.0, 0.3]))),
    (r"\|velocity\| beyond", dict(velocity=np.array([0.0, 0.0, -50.0]))),
    ("quaternion norm", dict(quat_wxyz=np.array([1.0, 1.0, 0.0, 0.0]))),
    ("quaternion norm", dict(quat_wxyz=np.array([1e300, 0.0, 0.0, 0.0]))),
    ("quaternion norm", dict(quat_wxyz=np.zeros(4))),
    ("gripper width", dict(gripper_width=math.inf)),
    ("gripper width", dict(gripper_width=-0.01)),
    ("not a finite time", dict(t_sent=math.nan)),
    ("not a finite time", dict(t_sent=1e300)),
]


@pytest.mark.parametrize(("reason", "fields"), BAD_TARGETS)
def test_bad_targets_are_refused_on_both_sides(reason: str, fields: dict) -> None:
    bad = _target(**fields)
    with pytest.raises(ProtocolError, match=reason):
        codec.encode_target(bad)
    wire = list(codec._TARGET.unpack(codec.encode_target(_target())))
    wire[1], wire[2], wire[4], wire[5] = bad.kind, bad.flags, bad.seq, bad.t_sent
    wire[6:9], wire[9:13], wire[13:16] = bad.position, bad.quat_wxyz, bad.velocity
    wire[16] = bad.gripper_width
    with pytest.raises(ProtocolError, match=reason):
        codec.decode_target(codec._TARGET.pack(*wire))


@pytest.mark.parametrize(
    ("reason", "fields"),
    [
        ("not a u64", dict(seq=-1)),
        ("not a u64", dict(seq=2**64)),
        ("shape", dict(position=np.zeros(4))),
    ],
)
def test_unencodable_targets_are_refused(reason: str, fields: dict) -> None:
    with pytest.raises(ProtocolError, match=reason):
        codec.encode_target(_target(**fields))


def test_wire_only_faults_are_refused() -> None:
    good = codec.encode_target(_target())
    with pytest.raises(ProtocolError, match="wrong size 111"):
        codec.decode_target(good[:-1])
    with pytest.raises(ProtocolError, match="wrong size 113"):
        codec.decode_target(good + b"\0")
    with pytest.raises(ProtocolError, match="wrong version 3"):
        codec.decode_target(b"\x03" + good[1:])
    with pytest.raises(ProtocolError, match="reserved"):  # v1 has no stream
        codec.decode_target(b"\x01" + good[1:4] + b"\x01" + good[5:])
    state = codec.encode_state(codec.decode_state(_state_bytes()))
    with pytest.raises(ProtocolError, match="wrong version"):
        codec.decode_state(b"\x00" + state[1:])
    with pytest.raises(ProtocolError, match="reserved"):
        codec.decode_state(state[:3] + b"\x01" + state[4:])
    with pytest.raises(ProtocolError, match="reserved"):  # v1 has no stream
        codec.decode_state(b"\x01" + state[1:-4] + b"\x01\0\0\0")
    with pytest.raises(ProtocolError, match="NaN"):
        codec.decode_state(state[:16] + struct.pack("<d", math.nan) + state[24:])
    with pytest.raises(ProtocolError, match="wrong size"):
        codec.decode_state(state[:100])


def _state_bytes() -> bytes:
    return struct.pack("<B7xQ30d4I", 1, 3, *([0.0] * 25), 1.0, 0.0, 0.0, 0.0, 0.02, 1, 2, 3, 0)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_escape_as_anything_but_protocol_error(raw: bytes) -> None:
    for decode in (codec.decode_target, codec.decode_state):
        with contextlib.suppress(ProtocolError):
            decode(raw)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=codec.TARGET_SIZE, max_size=codec.TARGET_SIZE))
def test_right_size_random_targets_decode_only_when_valid(raw: bytes) -> None:
    """Whatever decode lets through, the sender's validator would also let through."""
    try:
        t = codec.decode_target(raw)
    except ProtocolError:
        return
    codec.validate_target(t)
    assert codec.encode_target(t)[1:] == raw[1:]  # a v1 target is re-encoded as v2


def test_a_target_carries_its_stream_and_a_state_the_stream_it_follows() -> None:
    """Version 2: the stream id where v1 has zeros; v1 messages still decode, as stream 0."""
    buf = codec.encode_target(_target(stream=0xDEADBEEF))
    assert buf[0] == 2 and struct.unpack_from("<I", buf, 4)[0] == 0xDEADBEEF
    assert codec.decode_target(buf).stream == 0xDEADBEEF
    v1 = b"\x01" + codec.encode_target(_target())[1:]
    assert codec.decode_target(v1).stream == 0
    with pytest.raises(ProtocolError, match="stream"):
        codec.encode_target(_target(stream=2**32))
    state = codec.decode_state(_state_bytes())  # a v1 state
    assert state.stream == 0
    buf = codec.encode_state(dataclasses.replace(state, stream=7))
    assert buf[0] == 2 and codec.decode_state(buf).stream == 7
    with pytest.raises(ProtocolError, match="stream"):
        codec.encode_state(dataclasses.replace(state, stream=-1))


def test_a_state_says_whether_the_robot_is_disarmed() -> None:
    state = codec.decode_state(_state_bytes())
    assert not state.disarmed
    buf = codec.encode_state(dataclasses.replace(state, disarmed=True))
    assert buf[1] == 0x01 and codec.decode_state(buf).disarmed
    with pytest.raises(ProtocolError, match="unknown flags"):
        codec.decode_state(buf[:1] + b"\x03" + buf[2:])
    with pytest.raises(ProtocolError, match="reserved"):  # v1 has no flags
        codec.decode_state(b"\x01" + buf[1:-4] + b"\0\0\0\0")
