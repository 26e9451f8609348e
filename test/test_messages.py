"""Every fcp_gait_msgs type crosses a process boundary intact, field by field.

One process publishes a sample of each of the six types in which every field (nested
ones included) holds a non-default value: fixed arrays, NaN, infinities, -0.0, the
largest float64 and the largest unsigned integers, the constants of the messages.  The
other process receives it over DDS and compares every leaf bit-exactly.  Both directions
are tested: subprocess -> test process, and test process -> subprocess.

Run as a script, this file is the other side:
    python test_messages.py publish      publish the samples every 50 ms until SIGINT
    python test_messages.py receive      receive all six, compare, print OK lines, exit 0
"""
from __future__ import annotations

import math
import numbers
import struct
import sys
import time
from pathlib import Path

import pytest

TYPES = ("LegState", "LegCommand", "ForeLegPosition", "Contact", "InMode4", "SteeringCommand")
TOPIC = "/fcp_test/{}"
THIS = Path(__file__).resolve()


# --------------------------------------------------------------------------- samples

def _header(msg, sec: int, nanosec: int, frame_id: str):
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.header.frame_id = frame_id


def sample(name: str):
    """A message of type ``name`` with a distinctive, non-default value in every field."""
    from fcp_gait_msgs import msg as m

    U64, U32 = 2**64 - 1, 2**32 - 1
    if name == "LegState":
        x = m.LegState()
        _header(x, 2_147_483_647, 999_999_999, "leg_R10")
        x.tick = U64
        x.segment = 10
        x.side = m.LegState.SIDE_RIGHT
        x.joint_angles = [0.1, -1.2345678901234567, 2.8]
        x.joint_velocities = [5e-324, -0.0, 123456.789]
        x.tip_position = [-0.3, 0.375, 0.4]
        x.contact = True
        x.normal_force = 1.7976931348623157e308
        x.intersegment_yaw = -0.25
        x.intersegment_pitch = math.pi / 7
        x.trunk_pose.position.x = 1.5
        x.trunk_pose.position.y = -2.25
        x.trunk_pose.position.z = 1e-17
        x.trunk_pose.orientation.x = 0.01
        x.trunk_pose.orientation.y = -0.02
        x.trunk_pose.orientation.z = math.sin(0.15)
        x.trunk_pose.orientation.w = math.cos(0.15)
        x.probe_depths = [math.nan, 0.42, math.inf]
        x.rear_contact_tick = -1
        x.partner_in_mode_4_tick = 2**63 - 1
    elif name == "LegCommand":
        x = m.LegCommand()
        _header(x, 7, 10_000_000, "leg_L1")
        x.tick = U64 - 1
        x.segment = 255
        x.side = m.LegState.SIDE_RIGHT
        x.desired_joint_angles = [-1.45, 2.8, -2.8]
        x.desired_tip_position = [0.05, 0.4, -0.1]
        x.mode = 4
        x.ik_clamped = True
        x.contact_tick = -(2**63)
        x.in_mode_4_tick = 123_456_789
        x.tip_position = [0.25, -0.4, 0.15]               # the ForeLegPosition it carries
        x.contact_point = [-0.0, math.inf, math.nan]
        x.propulsion_distance = 0.035
        x.heading_reference = 3 * math.pi / 4
        x.speed_propulsion_distance = 0.012
        x.kd = 7.0
    elif name == "ForeLegPosition":
        x = m.ForeLegPosition()
        _header(x, 1, 1, "leg_R3")
        x.tick = 123_456_789_012
        x.segment = 3
        x.side = m.LegState.SIDE_RIGHT
        x.mode = 3
        x.tip_position = [0.3, 0.375, 0.2]
        x.contact_point = [math.nan, -math.inf, -0.0]
        x.propulsion_distance = 0.04
        x.heading_reference = -math.pi / 3
        x.speed_propulsion_distance = 0.008
    elif name == "Contact":
        x = m.Contact()
        _header(x, 60, 500_000_000, "leg_R4")
        x.tick = 6000
        x.segment = 4
        x.side = m.LegState.SIDE_RIGHT
        x.contact_count = U32
    elif name == "InMode4":
        x = m.InMode4()
        _header(x, 3, 20_000_000, "leg_R2")
        x.tick = 302
        x.segment = 2
        x.side = m.LegState.SIDE_RIGHT
        x.in_mode_4 = True
        x.ready_to_leave = True
    elif name == "SteeringCommand":
        x = m.SteeringCommand()
        _header(x, 12, 340_000_000, "odom")
        x.tick = 1234
        x.command = m.SteeringCommand.COMMAND_LEFT
        x.allocation = m.SteeringCommand.ALLOCATION_LEFT
        x.propulsion_distance_left = 0.01
        x.propulsion_distance_right = 0.04
        x.sequence = U32
        x.turn_rate = -0.1
    else:
        raise KeyError(name)
    return x


def msg_class(name: str):
    from fcp_gait_msgs import msg as m
    return getattr(m, name)


def leaves(msg, prefix: str = ""):
    """(dotted field name, value) of every primitive field, array elements one by one."""
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if hasattr(value, "get_fields_and_field_types"):
            yield from leaves(value, f"{prefix}{field}.")
        elif hasattr(value, "__len__") and not isinstance(value, (str, bytes)):
            for i, v in enumerate(value):
                yield f"{prefix}{field}[{i}]", v
        else:
            yield f"{prefix}{field}", value


def _bits(v):
    """A comparable identity of a leaf value: exact bits for floats (NaN == NaN, -0.0 != 0.0)."""
    if isinstance(v, bool) or type(v).__name__ in ("bool", "bool_"):
        return ("b", bool(v))
    if isinstance(v, numbers.Integral):
        return ("i", int(v))
    if isinstance(v, numbers.Real):
        return ("f", struct.pack("<d", float(v)))
    return (type(v).__name__, v)


def differences(expected, received) -> list[str]:
    """Leaves whose received value is not bit-identical to the expected one."""
    if type(expected) is not type(received):
        return [f"type {type(received).__name__} != {type(expected).__name__}"]
    exp, got = list(leaves(expected)), list(leaves(received))
    if [k for k, _ in exp] != [k for k, _ in got]:
        return [f"fields {[k for k, _ in got]} != {[k for k, _ in exp]}"]
    return [f"{k}: received {g!r}, sent {e!r}" for (k, e), (_, g) in zip(exp, got)
            if _bits(e) != _bits(g)]


def fixed_arrays_ok(msg) -> list[str]:
    """Every float64[3] field arrives as 3 float64 values."""
    problems = []
    for field, ftype in msg.get_fields_and_field_types().items():
        if ftype == "double[3]":
            value = getattr(msg, field)
            if len(value) != 3 or str(getattr(value, "dtype", "float64")) != "float64":
                problems.append(f"{field}: {value!r}")
    return problems


# --------------------------------------------------------------------------- in-process checks

@pytest.mark.parametrize("name", TYPES)
def test_sample_sets_every_field(name):
    """The samples exercise every field: none is left at its default (guards new fields)."""
    default = dict(leaves(msg_class(name)()))
    same = [k for k, v in leaves(sample(name)) if _bits(v) == _bits(default[k])]
    assert not same, f"{name}: give these fields a non-default sample value: {same}"


def test_constants():
    from fcp_gait_msgs.msg import LegState, SteeringCommand
    from fcp_gait_ros.core.messages import AllocationMode, Command

    assert (LegState.SIDE_LEFT, LegState.SIDE_RIGHT) == (0, 1)
    for c in Command:
        assert getattr(SteeringCommand, f"COMMAND_{c.name}") == c.value
    for a in AllocationMode:
        assert getattr(SteeringCommand, f"ALLOCATION_{a.name}") == a.value
    constants = {k for k in dir(SteeringCommand) if k.isupper() and not k.startswith("_")}
    assert {f"COMMAND_{c.name}" for c in Command} | {f"ALLOCATION_{a.name}" for a in AllocationMode} \
        <= constants


@pytest.mark.parametrize("name", TYPES)
def test_cdr_round_trip(name):
    from rclpy.serialization import deserialize_message, serialize_message

    msg = sample(name)
    back = deserialize_message(serialize_message(msg), msg_class(name))
    assert differences(msg, back) == []


# --------------------------------------------------------------------------- across processes

def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.ros
def test_subprocess_to_test_process(procs, rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    publisher = procs.start_python(THIS, "publish", name="publisher", timeout=60)
    node = rclpy.create_node("fcp_test_receiver", context=rclpy_context)
    received: dict[str, object] = {}
    for name in TYPES:
        node.create_subscription(msg_class(name), TOPIC.format(name),
                                 lambda msg, name=name: received.setdefault(name, msg), _qos())
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    deadline = time.monotonic() + 30
    while len(received) < len(TYPES) and time.monotonic() < deadline and publisher.running:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()
    assert set(received) == set(TYPES), (
        f"received only {sorted(received)} within 30 s; publisher output:\n{publisher.output()}")
    assert publisher.stop() == 0, f"publisher did not exit cleanly on SIGINT:\n{publisher.output()}"
    for name in TYPES:
        assert differences(sample(name), received[name]) == [], name
        assert fixed_arrays_ok(received[name]) == [], name


@pytest.mark.ros
def test_test_process_to_subprocess(procs, rclpy_context):
    import rclpy

    receiver = procs.start_python(THIS, "receive", name="receiver", timeout=60)
    receiver.wait_for_output("READY", timeout=30)
    node = rclpy.create_node("fcp_test_sender", context=rclpy_context)
    pubs = {name: node.create_publisher(msg_class(name), TOPIC.format(name), _qos())
            for name in TYPES}
    samples = {name: sample(name) for name in TYPES}
    deadline = time.monotonic() + 30
    while receiver.running and time.monotonic() < deadline:
        for name in TYPES:
            pubs[name].publish(samples[name])
        time.sleep(0.05)
    node.destroy_node()
    code = receiver.wait(timeout=5)
    out = receiver.output()
    assert code == 0, f"receiver exited with {code}:\n{out}"
    for name in TYPES:
        assert f"OK {name}" in out, out


# --------------------------------------------------------------------------- the other side

def _publish_main() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("fcp_test_publisher")
    pubs = {name: node.create_publisher(msg_class(name), TOPIC.format(name), _qos())
            for name in TYPES}
    samples = {name: sample(name) for name in TYPES}

    def tick():
        for name in TYPES:
            pubs[name].publish(samples[name])

    node.create_timer(0.05, tick)
    print("READY", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _receive_main() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("fcp_test_checker")
    done: dict[str, list[str]] = {}

    def on_msg(msg, name):
        if name not in done:
            problems = differences(sample(name), msg) + fixed_arrays_ok(msg)
            done[name] = problems
            print(f"OK {name}" if not problems else f"MISMATCH {name}: {problems}", flush=True)

    for name in TYPES:
        node.create_subscription(msg_class(name), TOPIC.format(name),
                                 lambda msg, name=name: on_msg(msg, name), _qos())
    print("READY", flush=True)
    try:
        while len(done) < len(TYPES):
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if all(not p for p in done.values()) else 1


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else ""
    if mode == "publish":
        sys.exit(_publish_main())
    if mode == "receive":
        sys.exit(_receive_main())
    sys.exit(f"usage: {sys.argv[0]} publish|receive")
