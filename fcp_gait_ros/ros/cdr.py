"""The nodes' hot path: core dataclasses <-> serialized CDR bytes, without message objects.

Measured on this machine (rclpy 7.1.6, Fast DDS): publishing a LegState message object
costs ~24 us (most of it converting the Python object for serialization), receiving one
~43 us (rclpy builds the message object: Header, Time, Pose, Point, Quaternion, four
numpy arrays) -- against ~5 us to publish ready bytes and ~3 us to pack or unpack them
with :mod:`struct`.  With about 100 messages per control tick that is most of the
graph's per-tick Python work, so the leg and simulator nodes publish bytes
(``Publisher.publish`` accepts serialized messages) and subscribe with ``raw=True``.

The encoding is the one rmw_fastrtps writes (plain CDR, little endian: the 4-byte
encapsulation header ``00 01 00 00``, every primitive aligned to its size counted from
the end of that header, strings as uint32 length incl. the NUL, no trailing padding);
test/test_ros_cdr.py checks every type both ways against ``rclpy.serialization``, on
values that include NaN, -0.0, subnormals and infinities; float64 values are copied
bit for bit.  The one decoder of the project's own messages: the nodes, the bag tools
and the report all read them here.  Stamps are tick * control period in integer
nanoseconds (:class:`StampMaker`).
"""
from __future__ import annotations

import math
import struct
from functools import lru_cache

import numpy as np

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
from fcp_gait_ros.core.tickjoin import Announce, Published

__all__ = ["ENCAPSULATION", "StampMaker", "Codec", "LEG_STATE", "LEG_COMMAND", "FORE_POSITION", "CONTACT", "IN_MODE_4",
           "STEERING", "encode_clock", "decode_clock_ns", "stamp_ns", "tick_of", "ENCODERS", "DECODERS",
           "decode_announce", "decode_command_carrying", "decode_command_published"]

ENCAPSULATION = b"\x00\x01\x00\x00"     # CDR, little endian
_SIDES = (Side.LEFT, Side.RIGHT)
_SIZE = {"i": 4, "I": 4, "q": 8, "Q": 8, "B": 1, "?": 1, "d": 8}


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


def _layout(fields: str, frame_len: int) -> tuple[struct.Struct, int]:
    """A Struct for a message whose body is std_msgs/Header with a frame id of
    ``frame_len`` bytes (without the NUL) followed by ``fields`` (struct codes, one per
    value, e.g. "QBB3d"), with CDR alignment; and the offset of the first field."""
    fmt = ["<4s", "iI", "I", f"{frame_len + 1}s"]
    offset = 4 + 4 + 4 + frame_len + 1                 # body offset after the string
    first = None
    i = 0
    while i < len(fields):
        count = 1
        j = i
        while fields[j].isdigit():
            j += 1
        if j > i:
            count = int(fields[i:j])
        code = fields[j]
        size = _SIZE[code]
        pad = (-offset) % size
        if pad:
            fmt.append(f"{pad}x")
            offset += pad
        if first is None:
            first = offset
        fmt.append(f"{count}{code}" if count > 1 else code)
        offset += size * count
        i = j + 1
    return struct.Struct("".join(fmt)), first


class Codec:
    """Encoder/decoder of one message type (any frame id length)."""

    def __init__(self, fields: str):
        self.fields = fields

    @lru_cache(maxsize=64)  # noqa: B019 -- the codecs are module-level constants, alive for the process anyway
    def struct_for(self, frame_len: int) -> struct.Struct:
        return _layout(self.fields, frame_len)[0]

    def header(self, data: bytes) -> tuple[int, int, str, struct.Struct]:
        """(sec, nanosec, frame id, Struct of the whole message) of serialized bytes."""
        if data[:4] != ENCAPSULATION:
            raise ValueError(f"not little-endian plain CDR (encapsulation {data[:4]!r})")
        sec, nsec, n = struct.unpack_from("<iII", data, 4)
        frame = data[16:16 + n - 1].decode()
        return sec, nsec, frame, self.struct_for(n - 1)

    def pack(self, stamp_ns: int, frame: bytes, *values) -> bytes:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        return self.struct_for(len(frame)).pack(ENCAPSULATION, sec, nsec, len(frame) + 1, frame, *values)

    def unpack(self, data: bytes) -> tuple:
        """The field values after the header (a tuple)."""
        n = struct.unpack_from("<I", data, 12)[0]
        return self.struct_for(n - 1).unpack_from(data)[5:]   # (DDS may pad the payload to 4 bytes)


LEG_STATE = Codec("QBB3d3d3d?ddd3d4d3dqq")          # ... rear_contact_tick, partner_in_mode_4_tick
LEG_COMMAND = Codec("QBB3d3dB?qq3d3ddddd")          # ... in_mode_4_tick, the ForeLegPosition it carries, kd
FORE_POSITION = Codec("QBBB3d3dddd")
CONTACT = Codec("QBBI")
IN_MODE_4 = Codec("QBB??")
STEERING = Codec("QBBddId")

_CLOCK = struct.Struct("<4siI")


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock of a time in nanoseconds."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return _CLOCK.pack(ENCAPSULATION, sec, nsec)


def decode_clock_ns(data: bytes) -> int:
    _, sec, nsec = _CLOCK.unpack(data)
    return sec * 1_000_000_000 + nsec


def stamp_ns(data: bytes) -> int:
    """The stamp of any serialized message whose first field is a std_msgs/Header (the
    int32 sec and uint32 nanosec right after the encapsulation header)."""
    _, sec, nsec = _CLOCK.unpack_from(data)
    return sec * 1_000_000_000 + nsec


# --------------------------------------------------------------------------- dataclasses

def _a(values) -> np.ndarray:
    return np.array(values, dtype=np.float64)


_NO_ANNOUNCE, _NOT_PUBLISHED = Announce(), Published()


def encode_leg_state(s: LegState, stamp_ns: int, frame: bytes, announce: Announce = _NO_ANNOUNCE) -> bytes:
    """A LegState with the simulator's :class:`~fcp_gait_ros.core.tickjoin.Announce`."""
    tp, tq = s.trunk_position, s.trunk_orientation
    return LEG_STATE.pack(stamp_ns, frame, int(s.tick), int(s.segment), s.side.index,
                          *s.joint_angles, *s.joint_velocities, *s.tip_position, bool(s.contact),
                          float(s.normal_force), float(s.intersegment_yaw), float(s.intersegment_pitch),
                          float(tp[0]), float(tp[1]), float(tp[2]),
                          float(tq[0]), float(tq[1]), float(tq[2]), float(tq[3]), *s.probe_depths,
                          int(announce.rear_contact_tick), int(announce.partner_in_mode_4_tick))


def decode_leg_state(data: bytes) -> LegState:
    v = LEG_STATE.unpack(data)
    return LegState(tick=v[0], segment=v[1], side=_SIDES[v[2]], joint_angles=_a(v[3:6]),
                    joint_velocities=_a(v[6:9]), tip_position=_a(v[9:12]), contact=v[12],
                    normal_force=v[13], intersegment_yaw=v[14], intersegment_pitch=v[15],
                    trunk_position=_a(v[16:19]), trunk_orientation=_a(v[19:23]), probe_depths=_a(v[23:26]))


def decode_announce(data: bytes) -> Announce:
    """The :class:`~fcp_gait_ros.core.tickjoin.Announce` of a serialized LegState: its
    last two fields, read alone (the leg decodes the state itself once already)."""
    n = _U32.unpack_from(data, 12)[0]
    return Announce(*_ANNOUNCE.unpack_from(data, LEG_STATE.struct_for(n - 1).size - _ANNOUNCE.size))


#: the carried fields of a LegCommand that carries no position (the last segment's)
_NOTHING_CARRIED = (math.nan,) * 9


def encode_leg_command(c: LegCommand, stamp_ns: int, frame: bytes, published: Published = _NOT_PUBLISHED,
                       fore: ForeLegPosition | None = None) -> bytes:
    """A LegCommand with its leg's :class:`~fcp_gait_ros.core.tickjoin.Published` stamps
    and the ForeLegPosition ``fore`` of the same tick it carries for the rear leg (its
    ``mode`` is the command's; None: NaN fields -- nothing carried)."""
    if fore is None:
        carried = _NOTHING_CARRIED
    else:
        carried = (*fore.tip_position, *fore.contact_point, float(fore.propulsion_distance),
                   float(fore.heading_reference), float(fore.speed_propulsion_distance))
    return LEG_COMMAND.pack(stamp_ns, frame, int(c.tick), int(c.segment), c.side.index,
                            *c.desired_joint_angles, *c.desired_tip_position, int(c.mode), bool(c.ik_clamped),
                            int(published.contact_tick), int(published.in_mode_4_tick), *carried, float(c.kd))


def decode_command_carrying(data: bytes) -> tuple[LegCommand, ForeLegPosition]:
    """A serialized LegCommand and the ForeLegPosition it carries (one unpack; with
    ``sim.fore_position: in_command`` what its rear leg reads of it)."""
    v = LEG_COMMAND.unpack(data)
    return _command(v), _carried(v)


def _carried(v: tuple) -> ForeLegPosition:
    return ForeLegPosition(tick=v[0], segment=v[1], side=_SIDES[v[2]], mode=v[9], tip_position=_a(v[13:16]),
                           contact_point=_a(v[16:19]), propulsion_distance=v[19], heading_reference=v[20],
                           speed_propulsion_distance=v[21])


def decode_leg_command(data: bytes) -> LegCommand:
    return _command(LEG_COMMAND.unpack(data))


def decode_command_published(data: bytes) -> tuple[LegCommand, Published]:
    """A serialized LegCommand and its :class:`~fcp_gait_ros.core.tickjoin.Published`
    stamps (one unpack; what the simulator reads of it)."""
    v = LEG_COMMAND.unpack(data)
    return _command(v), Published(v[11], v[12])


def _command(v: tuple) -> LegCommand:
    return LegCommand(tick=v[0], segment=v[1], side=_SIDES[v[2]], desired_joint_angles=_a(v[3:6]),
                      desired_tip_position=_a(v[6:9]), mode=v[9], ik_clamped=v[10], kd=v[22])


def tick_of(data: bytes) -> int:
    """The ``tick`` of any serialized fcp_gait_msgs message (the uint64 right after the
    header), without decoding the rest."""
    n = _U32.unpack_from(data, 12)[0]
    offset = 16 + n
    offset += (-(offset - 4)) % 8
    return _U64.unpack_from(data, offset)[0]


_U32, _U64, _ANNOUNCE = struct.Struct("<I"), struct.Struct("<Q"), struct.Struct("<qq")


def encode_fore_position(f: ForeLegPosition, stamp_ns: int, frame: bytes) -> bytes:
    return FORE_POSITION.pack(stamp_ns, frame, int(f.tick), int(f.segment), f.side.index, int(f.mode),
                              *f.tip_position, *f.contact_point, float(f.propulsion_distance),
                              float(f.heading_reference), float(f.speed_propulsion_distance))


def decode_fore_position(data: bytes) -> ForeLegPosition:
    v = FORE_POSITION.unpack(data)
    return ForeLegPosition(tick=v[0], segment=v[1], side=_SIDES[v[2]], mode=v[3], tip_position=_a(v[4:7]),
                           contact_point=_a(v[7:10]), propulsion_distance=v[10], heading_reference=v[11],
                           speed_propulsion_distance=v[12])


def encode_contact(c: Contact, stamp_ns: int, frame: bytes) -> bytes:
    return CONTACT.pack(stamp_ns, frame, int(c.tick), int(c.segment), c.side.index, int(c.contact_count))


def decode_contact(data: bytes) -> Contact:
    v = CONTACT.unpack(data)
    return Contact(tick=v[0], segment=v[1], side=_SIDES[v[2]], contact_count=v[3])


def encode_in_mode_4(m: InMode4, stamp_ns: int, frame: bytes) -> bytes:
    return IN_MODE_4.pack(stamp_ns, frame, int(m.tick), int(m.segment), m.side.index, bool(m.in_mode_4),
                          bool(m.ready_to_leave))


def decode_in_mode_4(data: bytes) -> InMode4:
    v = IN_MODE_4.unpack(data)
    return InMode4(tick=v[0], segment=v[1], side=_SIDES[v[2]], in_mode_4=v[3], ready_to_leave=v[4])


def encode_steering(s: SteeringCommand, stamp_ns: int, frame: bytes = b"") -> bytes:
    return STEERING.pack(stamp_ns, frame, int(s.tick), int(s.command), int(s.allocation),
                         float(s.propulsion_distance_left), float(s.propulsion_distance_right), int(s.sequence),
                         float(s.turn_rate))


def decode_steering(data: bytes) -> SteeringCommand:
    v = STEERING.unpack(data)
    return SteeringCommand(tick=v[0], command=Command(v[1]), allocation=AllocationMode(v[2]),
                           propulsion_distance_left=v[3], propulsion_distance_right=v[4], sequence=v[5],
                           turn_rate=v[6])


ENCODERS = {LegState: encode_leg_state, LegCommand: encode_leg_command, ForeLegPosition: encode_fore_position,
            Contact: encode_contact, InMode4: encode_in_mode_4, SteeringCommand: encode_steering}
DECODERS = {LegState: decode_leg_state, LegCommand: decode_leg_command, ForeLegPosition: decode_fore_position,
            Contact: decode_contact, InMode4: decode_in_mode_4, SteeringCommand: decode_steering}
