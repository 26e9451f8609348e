"""fcp_gait_ros.ros.cdr (the nodes' serialized fast path) agrees with rclpy both ways:
rclpy deserializes our bytes to the same values, we decode rclpy's bytes to the same
values, lengths equal -- for every message type, frame ids of every length, values
including NaN, -0.0, subnormals, infinities; and the tick / clock helpers."""
from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import (AllocationMode, Command, Contact, ForeLegPosition, InMode4, LegCommand,
                                   LegState, SteeringCommand)

pytest.importorskip("rclpy")
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fcp_gait_ros.ros import cdr  # noqa: E402
from fcp_gait_ros.ros import convert as cv  # noqa: E402

from test_ros_convert import _same, samples  # noqa: E402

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
        return LegCommand(tick, seg, side, a(3), a(3), rng.randint(0, 255), rng.random() < 0.5)
    if cls is ForeLegPosition:
        return ForeLegPosition(tick, seg, side, rng.randint(0, 255), a(3), a(3), _rand_float(rng))
    if cls is Contact:
        return Contact(tick, seg, side, rng.randint(0, 2**32 - 1))
    if cls is InMode4:
        return InMode4(tick, seg, side, rng.random() < 0.5, rng.random() < 0.5)
    return SteeringCommand(tick, rng.choice(list(Command)), rng.choice(list(AllocationMode)), _rand_float(rng),
                           _rand_float(rng), rng.randint(0, 2**32 - 1))


def _both_ways(obj, frame: str):
    stamps = cv.StampMaker(0.01)
    stamp_ns = obj.tick * stamps.dt_ns
    ours = cdr.ENCODERS[type(obj)](obj, stamp_ns, frame.encode())
    msg = cv.to_msg(obj, stamps)
    msg.header.frame_id = frame
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    decoded = deserialize_message(ours, type(msg))
    assert decoded.header.frame_id == frame
    assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == stamp_ns
    _same(cv.from_msg(decoded), obj)                       # rclpy reads our bytes
    _same(cdr.DECODERS[type(obj)](theirs), obj)            # we read rclpy's bytes
    assert cdr.tick_of(ours) == cdr.tick_of(theirs) == obj.tick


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
