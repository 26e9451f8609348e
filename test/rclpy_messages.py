"""Test reference: core dataclasses <-> generated fcp_gait_msgs objects, field by field.

The package has one codec of its own messages (fcp_gait_ros/ros/cdr.py, struct layouts);
the tests check it against rclpy, whose messages they build here from the generated
classes -- independently of those layouts.  ``cv.to_msg(obj, stamps)`` /
``cv.from_msg(msg)`` (``import rclpy_messages as cv``); the setters' type checks stay on.
"""
from __future__ import annotations

import numpy as np

from fcp_gait_ros.core import messages
from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.messages import AllocationMode, Command
from fcp_gait_ros.ros.cdr import StampMaker

__all__ = ["to_msg", "from_msg", "StampMaker", "CARRIED", "command_carrying", "carried_of"]

_ENUMS = {"command": Command, "allocation": AllocationMode}


def to_msg(obj, stamps: StampMaker, frame: str | None = None):
    """The fcp_gait_msgs message of a core dataclass (frame id: the leg frame unless given)."""
    from fcp_gait_msgs import msg as m
    out = getattr(m, type(obj).__name__)()
    stamps.set(out.header.stamp, obj.tick)
    if frame is None and hasattr(obj, "segment"):
        frame = leg_name(obj.segment, obj.side)
    out.header.frame_id = frame or ""
    for name in obj.__slots__:
        v = getattr(obj, name)
        if name == "trunk_position":
            p = out.trunk_pose.position
            p.x, p.y, p.z = (float(x) for x in v)
        elif name == "trunk_orientation":
            q = out.trunk_pose.orientation
            q.x, q.y, q.z, q.w = (float(x) for x in v)
        elif name == "side":
            out.side = v.index
        elif isinstance(v, np.ndarray):
            setattr(out, name, np.asarray(v, dtype=np.float64))
        else:
            setattr(out, name, int(v) if name in _ENUMS else v)
    return out


def from_msg(msg):
    """The core dataclass of an fcp_gait_msgs message."""
    cls = getattr(messages, type(msg).__name__)
    values = {}
    for name in cls.__slots__:
        if name == "trunk_position":
            p = msg.trunk_pose.position
            values[name] = np.array((p.x, p.y, p.z))
        elif name == "trunk_orientation":
            q = msg.trunk_pose.orientation
            values[name] = np.array((q.x, q.y, q.z, q.w))
        elif name == "side":
            values[name] = (Side.LEFT, Side.RIGHT)[msg.side]
        else:
            v = getattr(msg, name)
            values[name] = _ENUMS[name](v) if name in _ENUMS else v
    return cls(**values)


#: the LegCommand fields that carry the leg's ForeLegPosition (sim.fore_position: in_command)
CARRIED = ("tip_position", "contact_point", "propulsion_distance", "heading_reference", "speed_propulsion_distance")


def command_carrying(command, fore, stamps: StampMaker, published=None):
    """The LegCommand message of ``command`` carrying the ForeLegPosition ``fore`` (and the
    Published stamps, if given)."""
    out = to_msg(command, stamps)
    for name in CARRIED:
        v = getattr(fore, name)
        setattr(out, name, np.asarray(v, dtype=np.float64) if isinstance(v, np.ndarray) else float(v))
    if published is not None:
        out.contact_tick, out.in_mode_4_tick = published.contact_tick, published.in_mode_4_tick
    return out


def carried_of(msg):
    """The ForeLegPosition a LegCommand message carries (its mode is the command's)."""
    return messages.ForeLegPosition(
        tick=msg.tick, segment=msg.segment, side=(Side.LEFT, Side.RIGHT)[msg.side], mode=msg.mode,
        **{name: (np.asarray(getattr(msg, name)) if name in ("tip_position", "contact_point")
                  else getattr(msg, name)) for name in CARRIED})
