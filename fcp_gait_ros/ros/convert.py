"""Plain dataclasses (fcp_gait_ros.core.messages) <-> fcp_gait_msgs, field by field.

Every float64 value crosses unchanged (no rounding, no float32): fixed arrays are
numpy float64 arrays on both sides, so a layout that runs over ROS computes with the
same numbers as the ``direct`` layout.  Stamps are tick * control period as
builtin_interfaces/Time computed in integer nanoseconds; frame ids are the sender's
leg frame (``leg_L3``) for the leg messages and ``odom`` for world poses.

Two styles:

* ``to_msg_*(obj, ...)`` / ``from_msg_*(msg)``: allocate a new message / dataclass;
* ``fill_*(msg, obj, ...)``: write into a preallocated message (the nodes' hot path:
  one message object per publisher, reused every tick).

Messages created here use ``check_fields=False`` (the generated setters' Python
assertions cost more than the rest of the conversion); the values written are always
of the right type (numpy float64 arrays, Python int/float/bool), which
test/test_ros_convert.py checks with the assertions switched on.
"""
from __future__ import annotations

import numpy as np

from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.messages import (AllocationMode, Command, Contact, ForeLegPosition, InMode4,
                                   LegCommand, LegState, SteeringCommand)

__all__ = ["StampMaker", "new_msg", "fill_leg_state", "from_msg_leg_state",
           "fill_leg_command", "from_msg_leg_command", "fill_fore_position",
           "from_msg_fore_position", "fill_contact", "from_msg_contact", "fill_in_mode_4",
           "from_msg_in_mode_4", "fill_steering", "from_msg_steering", "to_msg",
           "from_msg", "side_of", "F64"]

F64 = np.float64
_SIDES = (Side.LEFT, Side.RIGHT)


class StampMaker:
    """tick -> (sec, nanosec) of tick * control_dt_s, exactly, in integer nanoseconds."""

    def __init__(self, control_dt_s: float):
        self.dt_ns = int(round(control_dt_s * 1e9))
        if self.dt_ns <= 0:
            raise ValueError(f"control period {control_dt_s} s is not a positive number of ns")

    def sec_nanosec(self, tick: int) -> tuple[int, int]:
        return divmod(int(tick) * self.dt_ns, 1_000_000_000)

    def set(self, stamp, tick: int) -> None:
        """Write the stamp of ``tick`` into a builtin_interfaces/Time."""
        stamp.sec, stamp.nanosec = divmod(int(tick) * self.dt_ns, 1_000_000_000)

    def tick_of(self, stamp) -> int:
        """The tick a stamp stands for (inverse of :meth:`set`)."""
        return (stamp.sec * 1_000_000_000 + stamp.nanosec) // self.dt_ns


def new_msg(cls, frame_id: str = ""):
    """A message without the generated setters' checks, with its header's frame id."""
    msg = cls(check_fields=False)
    if frame_id and hasattr(msg, "header"):
        msg.header.frame_id = frame_id
    return msg


def side_of(index: int) -> Side:
    return _SIDES[index]


def _arr(value) -> np.ndarray:
    """A float64 array of a dataclass field (a copy only when it is not one already)."""
    if type(value) is np.ndarray and value.dtype == F64:
        return value
    return np.asarray(value, dtype=F64)


# --------------------------------------------------------------------------- LegState

def fill_leg_state(msg, s: LegState, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, s.tick)
    msg.tick = int(s.tick)
    msg.segment = int(s.segment)
    msg.side = s.side.index
    msg.joint_angles = _arr(s.joint_angles)
    msg.joint_velocities = _arr(s.joint_velocities)
    msg.tip_position = _arr(s.tip_position)
    msg.contact = bool(s.contact)
    msg.normal_force = float(s.normal_force)
    msg.intersegment_yaw = float(s.intersegment_yaw)
    msg.intersegment_pitch = float(s.intersegment_pitch)
    p, q = msg.trunk_pose.position, msg.trunk_pose.orientation
    tp, tq = s.trunk_position, s.trunk_orientation
    p.x, p.y, p.z = float(tp[0]), float(tp[1]), float(tp[2])
    q.x, q.y, q.z, q.w = float(tq[0]), float(tq[1]), float(tq[2]), float(tq[3])
    msg.probe_depths = _arr(s.probe_depths)


def from_msg_leg_state(msg) -> LegState:
    p, q = msg.trunk_pose.position, msg.trunk_pose.orientation
    return LegState(
        tick=msg.tick, segment=msg.segment, side=_SIDES[msg.side],
        joint_angles=msg.joint_angles, joint_velocities=msg.joint_velocities,
        tip_position=msg.tip_position, contact=msg.contact, normal_force=msg.normal_force,
        intersegment_yaw=msg.intersegment_yaw, intersegment_pitch=msg.intersegment_pitch,
        trunk_position=np.array((p.x, p.y, p.z)),
        trunk_orientation=np.array((q.x, q.y, q.z, q.w)),
        probe_depths=msg.probe_depths)


# --------------------------------------------------------------------------- LegCommand

def fill_leg_command(msg, c: LegCommand, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, c.tick)
    msg.tick = int(c.tick)
    msg.segment = int(c.segment)
    msg.side = c.side.index
    msg.desired_joint_angles = _arr(c.desired_joint_angles)
    msg.desired_tip_position = _arr(c.desired_tip_position)
    msg.mode = int(c.mode)
    msg.ik_clamped = bool(c.ik_clamped)


def from_msg_leg_command(msg) -> LegCommand:
    return LegCommand(tick=msg.tick, segment=msg.segment, side=_SIDES[msg.side],
                      desired_joint_angles=msg.desired_joint_angles,
                      desired_tip_position=msg.desired_tip_position,
                      mode=msg.mode, ik_clamped=msg.ik_clamped)


# --------------------------------------------------------------------------- neighbours

def fill_fore_position(msg, f: ForeLegPosition, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, f.tick)
    msg.tick = int(f.tick)
    msg.segment = int(f.segment)
    msg.side = f.side.index
    msg.mode = int(f.mode)
    msg.tip_position = _arr(f.tip_position)
    msg.contact_point = _arr(f.contact_point)
    msg.propulsion_distance = float(f.propulsion_distance)


def from_msg_fore_position(msg) -> ForeLegPosition:
    return ForeLegPosition(tick=msg.tick, segment=msg.segment, side=_SIDES[msg.side],
                           mode=msg.mode, tip_position=msg.tip_position,
                           contact_point=msg.contact_point,
                           propulsion_distance=msg.propulsion_distance)


def fill_contact(msg, c: Contact, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, c.tick)
    msg.tick = int(c.tick)
    msg.segment = int(c.segment)
    msg.side = c.side.index
    msg.contact_count = int(c.contact_count)


def from_msg_contact(msg) -> Contact:
    return Contact(tick=msg.tick, segment=msg.segment, side=_SIDES[msg.side],
                   contact_count=msg.contact_count)


def fill_in_mode_4(msg, m: InMode4, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, m.tick)
    msg.tick = int(m.tick)
    msg.segment = int(m.segment)
    msg.side = m.side.index
    msg.in_mode_4 = bool(m.in_mode_4)
    msg.ready_to_leave = bool(m.ready_to_leave)


def from_msg_in_mode_4(msg) -> InMode4:
    return InMode4(tick=msg.tick, segment=msg.segment, side=_SIDES[msg.side],
                   in_mode_4=msg.in_mode_4, ready_to_leave=msg.ready_to_leave)


def fill_steering(msg, s: SteeringCommand, stamps: StampMaker) -> None:
    stamps.set(msg.header.stamp, s.tick)
    msg.tick = int(s.tick)
    msg.command = int(s.command)
    msg.allocation = int(s.allocation)
    msg.propulsion_distance_left = float(s.propulsion_distance_left)
    msg.propulsion_distance_right = float(s.propulsion_distance_right)
    msg.sequence = int(s.sequence)


def from_msg_steering(msg) -> SteeringCommand:
    return SteeringCommand(tick=msg.tick, command=Command(msg.command),
                           allocation=AllocationMode(msg.allocation),
                           propulsion_distance_left=msg.propulsion_distance_left,
                           propulsion_distance_right=msg.propulsion_distance_right,
                           sequence=msg.sequence)


# --------------------------------------------------------------------------- generic

def _table():
    from fcp_gait_msgs import msg as m
    return {
        LegState: (m.LegState, fill_leg_state, from_msg_leg_state),
        LegCommand: (m.LegCommand, fill_leg_command, from_msg_leg_command),
        ForeLegPosition: (m.ForeLegPosition, fill_fore_position, from_msg_fore_position),
        Contact: (m.Contact, fill_contact, from_msg_contact),
        InMode4: (m.InMode4, fill_in_mode_4, from_msg_in_mode_4),
        SteeringCommand: (m.SteeringCommand, fill_steering, from_msg_steering),
    }


def to_msg(obj, stamps: StampMaker, check_fields: bool = False):
    """A new fcp_gait_msgs message of a core dataclass (frame id: the leg frame)."""
    cls, fill, _ = _table()[type(obj)]
    msg = cls(check_fields=check_fields)
    if hasattr(obj, "segment"):
        msg.header.frame_id = leg_name(obj.segment, obj.side)
    fill(msg, obj, stamps)
    return msg


def from_msg(msg):
    """The core dataclass of an fcp_gait_msgs message."""
    for cls, (mcls, _, back) in _table().items():
        if isinstance(msg, mcls):
            return back(msg)
    raise TypeError(f"not an fcp_gait_msgs message: {type(msg).__name__}")
