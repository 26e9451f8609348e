"""fcp_gait_ros.ros.cdr (the one decoder of the project's messages) agrees with rclpy both
ways: rclpy deserializes our bytes to the same values, we decode rclpy's bytes to the same
values, lengths equal -- for every message type, frame ids of every length, values
including NaN, -0.0, subnormals, infinities; and the tick / clock / stamp helpers.

The rclpy side is built field by field from the generated fcp_gait_msgs classes
(test/rclpy_messages.py), independently of the struct layouts of cdr.py."""
from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import (
    AllocationMode,
    Command,
    Contact,
    ForeLegPosition,
    InMode4,
    LegCommand,
    LegState,
    SteeringCommand,
)

pytest.importorskip("rclpy")
import rclpy_messages as cv  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fcp_gait_ros.ros import cdr  # noqa: E402

NASTY = [math.nan, -0.0, 5e-324, 1.7976931348623157e308, -math.inf, 0.1, -1.2345678901234567, 1e-300]


def _same(a, b) -> None:
    assert type(a) is type(b)
    for name in a.__slots__:
        va, vb = getattr(a, name), getattr(b, name)
        if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
            va, vb = np.asarray(va, dtype=np.float64), np.asarray(vb, dtype=np.float64)
            assert va.shape == vb.shape, name
            assert va.tobytes() == vb.tobytes(), (name, va, vb)
        elif isinstance(va, float) or isinstance(vb, float):
            assert struct.pack("<d", va) == struct.pack("<d", vb), (name, va, vb)
        else:
            assert va == vb and type(va) is type(vb), (name, va, vb)


def samples():
    a = lambda *v: np.array(v, dtype=np.float64)  # noqa: E731
    return [
        LegState(tick=123456, segment=3, side=Side.RIGHT, joint_angles=a(NASTY[0], NASTY[1], NASTY[2]),
                 joint_velocities=a(NASTY[3], NASTY[4], NASTY[5]), tip_position=a(-0.3, 0.375, 0.4),
                 contact=True, normal_force=NASTY[7], intersegment_yaw=-0.25, intersegment_pitch=math.pi / 7,
                 trunk_position=a(1.5, -2.25, 1e-17), trunk_orientation=a(0.01, -0.02, math.sin(0.15), math.cos(0.15)),
                 probe_depths=a(math.nan, 0.42, math.inf)),
        LegCommand(tick=0, segment=10, side=Side.LEFT, desired_joint_angles=a(-1.45, 2.8, -0.0),
                   desired_tip_position=a(0.05, 0.4, NASTY[6]), mode=4, ik_clamped=True, kd=7.0),
        ForeLegPosition(tick=7, segment=1, side=Side.LEFT, mode=3, tip_position=a(0.3, 0.375, 0.2),
                        contact_point=a(math.nan, math.nan, math.nan), propulsion_distance=0.04,
                        heading_reference=-math.pi, speed_propulsion_distance=NASTY[7]),
        Contact(tick=2**33, segment=4, side=Side.RIGHT, contact_count=2**32 - 1),
        InMode4(tick=302, segment=2, side=Side.RIGHT, in_mode_4=True, ready_to_leave=False),
        SteeringCommand(tick=99, command=Command.LEFT, allocation=AllocationMode.LEFT,
                        propulsion_distance_left=0.01, propulsion_distance_right=0.04, sequence=2**32 - 1,
                        turn_rate=-0.1),
    ]


SPECIAL = [math.nan, -0.0, 0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
           -math.inf, math.inf, 1e-300, -1.2345678901234567]


def _rand_float(rng):
    if rng.random() < 0.3:
        return rng.choice(SPECIAL)
    return struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]


def _random(cls, rng):
    a = lambda n: np.array([_rand_float(rng) for _ in range(n)])  # noqa: E731
    seg, side, tick = rng.randint(1, 255), rng.choice(list(Side)), rng.randint(0, 2**33)
    if cls is LegState:
        return LegState(tick, seg, side, a(3), a(3), a(3), rng.random() < 0.5, _rand_float(rng), _rand_float(rng),
                        _rand_float(rng), a(3), a(4), a(3))
    if cls is LegCommand:
        return LegCommand(tick, seg, side, a(3), a(3), rng.randint(0, 255), rng.random() < 0.5, _rand_float(rng))
    if cls is ForeLegPosition:
        return ForeLegPosition(tick, seg, side, rng.randint(0, 255), a(3), a(3), _rand_float(rng), _rand_float(rng),
                               _rand_float(rng))
    if cls is Contact:
        return Contact(tick, seg, side, rng.randint(0, 2**32 - 1))
    if cls is InMode4:
        return InMode4(tick, seg, side, rng.random() < 0.5, rng.random() < 0.5)
    return SteeringCommand(tick, rng.choice(list(Command)), rng.choice(list(AllocationMode)), _rand_float(rng),
                           _rand_float(rng), rng.randint(0, 2**32 - 1), _rand_float(rng))


def _both_ways(obj, frame: str):
    stamps = cdr.StampMaker(0.01)
    stamp_ns = obj.tick * stamps.dt_ns
    ours = cdr.ENCODERS[type(obj)](obj, stamp_ns, frame.encode())
    msg = cv.to_msg(obj, stamps, frame)
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    decoded = deserialize_message(ours, type(msg))
    assert decoded.header.frame_id == frame
    assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == stamp_ns
    _same(cv.from_msg(decoded), obj)                       # rclpy reads our bytes
    _same(cdr.DECODERS[type(obj)](theirs), obj)            # we read rclpy's bytes
    assert cdr.tick_of(ours) == cdr.tick_of(theirs) == obj.tick
    assert cdr.stamp_ns(ours) == cdr.stamp_ns(theirs) == stamp_ns


@pytest.mark.parametrize("obj", samples(), ids=lambda o: type(o).__name__)
def test_samples_both_ways(obj):
    _both_ways(obj, f"leg_{obj.side.value}{obj.segment}" if hasattr(obj, "segment") else "")


@pytest.mark.parametrize("cls", [LegState, LegCommand, ForeLegPosition, Contact, InMode4, SteeringCommand],
                         ids=lambda c: c.__name__)
def test_random_values_and_frame_lengths(cls):
    rng = random.Random(hash(cls.__name__) & 0xFFFF)
    for n in range(200):
        frame = "".join(rng.choice("abcdefgh_0123456789") for _ in range(n % 19))
        _both_ways(_random(cls, rng), frame)


def test_clock():
    from rosgraph_msgs.msg import Clock
    for ns in (0, 10_000_000, 123 * 10**9 + 450_000_000, (2**31 - 1) * 10**9 + 999_999_999):
        data = cdr.encode_clock(ns)
        m = deserialize_message(data, Clock)
        assert m.clock.sec * 10**9 + m.clock.nanosec == ns
        assert cdr.decode_clock_ns(serialize_message(m)) == ns


def test_rejects_big_endian_data():
    data = bytearray(cdr.encode_leg_command(samples()[1], 0, b"leg_L10"))
    data[1] = 0
    with pytest.raises(ValueError, match="little-endian"):
        cdr.LEG_COMMAND.header(bytes(data))


def test_stamps_are_integer_nanoseconds():
    st = cdr.StampMaker(0.01)
    assert st.sec_nanosec(0) == (0, 0)
    assert st.sec_nanosec(100) == (1, 0)
    assert st.sec_nanosec(12345) == (123, 450_000_000)
    # 0.001 s * 3 is not 0.003 in floating point; the stamps never drift
    st = cdr.StampMaker(0.001)
    assert st.sec_nanosec(3) == (0, 3_000_000)
    assert st.sec_nanosec(10**9) == (10**6, 0)
    from builtin_interfaces.msg import Time
    t = Time()
    st.set(t, 12_345_678)
    assert (t.sec, t.nanosec) == (12_345, 678_000_000) and st.tick_of(t) == 12_345_678


def test_the_announce_and_published_stamps_both_ways():
    from fcp_gait_msgs.msg import LegCommand as RosCommand
    from fcp_gait_msgs.msg import LegState as RosState
    from fcp_gait_ros.core.tickjoin import Announce, Published
    state, command = samples()[0], samples()[1]
    st = cdr.StampMaker(0.01)
    for a in (Announce(), Announce(7, 2**40), Announce(-1, 0)):
        data = cdr.encode_leg_state(state, state.tick * st.dt_ns, b"leg_R3", a)
        m = deserialize_message(data, RosState)
        assert (m.rear_contact_tick, m.partner_in_mode_4_tick) == (a.rear_contact_tick, a.partner_in_mode_4_tick)
        assert cdr.decode_announce(serialize_message(m)) == a
        _same(cdr.decode_leg_state(data), state)
    for p in (Published(), Published(3, 99), Published(2**62, -1)):
        data = cdr.encode_leg_command(command, 0, b"leg_L10", p)
        m = deserialize_message(data, RosCommand)
        assert (m.contact_tick, m.in_mode_4_tick) == (p.contact_tick, p.in_mode_4_tick)
        assert cdr.decode_command_published(serialize_message(m))[1] == p
    assert cdr.decode_announce(cdr.encode_leg_state(state, 0, b"x")) == Announce()       # default: none sent


def test_the_position_a_command_carries_both_ways():
    """With sim.fore_position: in_command the rear leg reads its fore leg's ForeLegPosition
    out of the fore leg's LegCommand: rclpy reads the carried fields we write, we read
    them out of rclpy's bytes (the mode is the command's), and the simulator's decoding
    of the command is the same with or without them."""
    from fcp_gait_msgs.msg import LegCommand as RosCommand
    from fcp_gait_ros.core.tickjoin import Published
    rng = random.Random(11)
    for _ in range(100):
        command = _random(LegCommand, rng)
        fore = _random(ForeLegPosition, rng)
        fore.tick, fore.segment, fore.side, fore.mode = command.tick, command.segment, command.side, command.mode
        frame = f"leg_{command.side.value}{command.segment}"
        data = cdr.encode_leg_command(command, 0, frame.encode(), Published(3, 4), fore)
        m = deserialize_message(data, RosCommand)
        for name in ("tip_position", "contact_point"):
            assert np.asarray(getattr(m, name)).tobytes() == getattr(fore, name).tobytes(), name
        for name in ("propulsion_distance", "heading_reference", "speed_propulsion_distance"):
            assert struct.pack("<d", getattr(m, name)) == struct.pack("<d", getattr(fore, name)), name
        _same(cdr.decode_command_carrying(serialize_message(m))[1], fore)
        _same(cdr.decode_leg_command(data), command)
        assert cdr.decode_command_published(data)[1] == Published(3, 4)
    empty = cdr.decode_command_carrying(cdr.encode_leg_command(samples()[1], 0, b"leg_L10"))[1]
    assert np.isnan(empty.tip_position).all() and math.isnan(empty.propulsion_distance)   # nothing carried
