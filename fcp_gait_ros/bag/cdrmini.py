"""Decoding the few standard messages the bag tools read, from CDR bytes, without rclpy.

``fcp-bag resim`` and the run summary of ``fcp-bag info`` read ``std_msgs/String`` (teleop
words, status JSON) and ``geometry_msgs/PoseArray`` (trunk poses) from the bag; the
project's own messages come from :mod:`fcp_gait_ros.ros.cdr` (also pure ``struct``).
Plain little-endian CDR (encapsulation ``00 01 00 00``), alignment counted from the end of
the 4-byte encapsulation header; float64 values are returned bit for bit.
test/test_bag_resim.py checks both decoders against ``rclpy.serialization``.
"""
from __future__ import annotations

import struct

import numpy as np

__all__ = ["decode_string", "decode_pose_array", "decode_stamp_ns"]

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _check(data: bytes) -> None:
    if data[:2] != b"\x00\x01":
        raise ValueError(f"not little-endian plain CDR (encapsulation {bytes(data[:4])!r})")


def decode_string(data: bytes) -> str:
    """std_msgs/String -> its text."""
    _check(data)
    (n,) = _U32.unpack_from(data, 4)
    return bytes(data[8:8 + n - 1]).decode("utf-8", "replace") if n else ""


def decode_stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of a message whose first field is std_msgs/Header."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def decode_pose_array(data: bytes) -> tuple[int, str, np.ndarray]:
    """geometry_msgs/PoseArray -> (stamp ns, frame id, poses N x 7: x y z qx qy qz qw)."""
    _check(data)
    sec, nsec = _STAMP.unpack_from(data, 4)
    (n,) = _U32.unpack_from(data, 12)
    frame = bytes(data[16:16 + n - 1]).decode("utf-8", "replace") if n else ""
    off = 16 + n                               # absolute offset; body starts at 4
    off += (-(off - 4)) % 4
    (count,) = _U32.unpack_from(data, off)
    off += 4
    if count == 0:                             # no padding to the float64s follows
        return sec * 1_000_000_000 + nsec, frame, np.empty((0, 7), dtype=np.float64)
    off += (-(off - 4)) % 8
    poses = np.frombuffer(data, dtype="<f8", count=7 * count, offset=off).reshape(count, 7)
    return sec * 1_000_000_000 + nsec, frame, poses.astype(np.float64)
