"""fcp_gait_ros.ros.convert: core dataclasses <-> fcp_gait_msgs, bit-exactly.

Every float64 crosses unchanged (NaN, -0.0, subnormals, infinities, the largest
double), through the message object and through CDR serialization; stamps are
tick * control period in integer nanoseconds; frame ids are the leg frames.  The
messages written by convert.py are also valid with the generated setters' type
assertions switched on.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import (AllocationMode, Command, Contact, ForeLegPosition, InMode4, LegCommand,
                                   LegState, SteeringCommand)

rclpy = pytest.importorskip("rclpy")
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fcp_gait_ros.ros import convert as cv  # noqa: E402

NASTY = [math.nan, -0.0, 5e-324, 1.7976931348623157e308, -math.inf, 0.1, -1.2345678901234567, 1e-300]


def _bits(value) -> bytes:
    if isinstance(value, np.ndarray):
        assert value.dtype == np.float64, value.dtype
        return value.tobytes()
    if isinstance(value, float):
        return struct.pack("<d", value)
    return repr(value).encode()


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
                   desired_tip_position=a(0.05, 0.4, NASTY[6]), mode=4, ik_clamped=True),
        ForeLegPosition(tick=7, segment=1, side=Side.LEFT, mode=3, tip_position=a(0.3, 0.375, 0.2),
                        contact_point=a(math.nan, math.nan, math.nan), propulsion_distance=0.04),
        Contact(tick=2**33, segment=4, side=Side.RIGHT, contact_count=2**32 - 1),
        InMode4(tick=302, segment=2, side=Side.RIGHT, in_mode_4=True, ready_to_leave=False),
        SteeringCommand(tick=99, command=Command.LEFT, allocation=AllocationMode.LEFT,
                        propulsion_distance_left=0.01, propulsion_distance_right=0.04, sequence=2**32 - 1),
    ]


@pytest.mark.parametrize("obj", samples(), ids=lambda o: type(o).__name__)
def test_round_trip_through_cdr_is_bit_exact(obj):
    stamps = cv.StampMaker(0.01)
    msg = cv.to_msg(obj, stamps, check_fields=True)      # the setters' assertions accept it
    data = serialize_message(msg)
    back = cv.from_msg(deserialize_message(data, type(msg)))
    if isinstance(obj, SteeringCommand):
        assert back.command is obj.command and back.allocation is obj.allocation
    _same(back, obj)
    # the stamp is the tick's sim time, exactly
    sec, nsec = msg.header.stamp.sec, msg.header.stamp.nanosec
    assert sec * 10**9 + nsec == obj.tick * 10_000_000
    assert stamps.tick_of(msg.header.stamp) == obj.tick
    if hasattr(obj, "segment"):
        assert msg.header.frame_id == f"leg_{obj.side.value}{obj.segment}"


def test_leg_state_trunk_pose_fields():
    s = samples()[0]
    msg = cv.to_msg(s, cv.StampMaker(0.01))
    p, q = msg.trunk_pose.position, msg.trunk_pose.orientation
    assert (p.x, p.y, p.z) == tuple(s.trunk_position)
    assert (q.x, q.y, q.z, q.w) == tuple(s.trunk_orientation)
    assert msg.side == 1 and msg.segment == 3 and msg.contact is True


def test_fill_reuses_a_preallocated_message_without_leaking_state():
    from fcp_gait_msgs.msg import LegCommand as M
    stamps = cv.StampMaker(0.01)
    m = cv.new_msg(M, "leg_L1")
    c1, c2 = samples()[1], LegCommand(tick=5, segment=10, side=Side.LEFT,
                                      desired_joint_angles=np.array([1.0, 2.0, 3.0]),
                                      desired_tip_position=np.zeros(3), mode=1, ik_clamped=False)
    # (compare decoded values: the CDR padding bytes rclpy leaves are not initialised)
    cv.fill_leg_command(m, c1, stamps)
    _same(cv.from_msg(deserialize_message(serialize_message(m), M)), c1)
    cv.fill_leg_command(m, c2, stamps)
    _same(cv.from_msg(deserialize_message(serialize_message(m), M)), c2)
    cv.fill_leg_command(m, c1, stamps)
    _same(cv.from_msg(deserialize_message(serialize_message(m), M)), c1)


def test_stamps_are_integer_nanoseconds():
    st = cv.StampMaker(0.01)
    assert st.sec_nanosec(0) == (0, 0)
    assert st.sec_nanosec(100) == (1, 0)
    assert st.sec_nanosec(12345) == (123, 450_000_000)
    # 0.001 s * 3 is not 0.003 in floating point; the stamps never drift
    st = cv.StampMaker(0.001)
    assert st.sec_nanosec(3) == (0, 3_000_000)
    assert st.sec_nanosec(10**9) == (10**6, 0)
