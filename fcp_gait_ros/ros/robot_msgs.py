"""Serialized CDR bytes of the robot-state messages the simulator publishes:
``tf2_msgs/TFMessage`` (``/tf``, ``/tf_static``), ``sensor_msgs/JointState``
(``/joint_states``) and ``sensor_msgs/Imu`` (``/fcp/head/imu``).

Why not message objects (measured here, rclpy 7.1.6, N = 10): building the TFMessage of the
79 moving frames as ``TransformStamped`` objects and serializing it took 11.6 ms of Python,
on the simulator's side of the lockstep; reading the transforms and encoding them here takes
0.043 ms.  Every
message of one topic has the same frame names and array lengths, so its bytes have one
fixed layout: the constant parts (string lengths and names, covariances, padding) are laid
out once in a template, and each message writes only the stamps and the float64 values
into a copy of it, through numpy index arrays.

The encoding is the one rclpy.serialization writes (plain CDR, little endian: the
encapsulation header ``00 01 00 00``, each primitive aligned to its size counted from the
end of that header, strings as uint32 length including the NUL); test/test_viz_frames.py
compares every encoder with ``rclpy.serialization.serialize_message`` of the same message.
No rclpy at import time.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from fcp_gait_ros.ros.cdr import ENCAPSULATION

__all__ = ["TfEncoder", "JointStateEncoder", "ImuEncoder"]

_U32 = struct.Struct("<I")


class _Layout:
    """A CDR message under construction: constant bytes, and the offsets of the slots a
    message fills in (uint32/int32 and float64)."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION)

    def _align(self, size: int) -> None:
        self.buf += b"\0" * ((-(len(self.buf) - 4)) % size)

    def u32(self, value: int = 0) -> int:
        self._align(4)
        offset = len(self.buf)
        self.buf += _U32.pack(value)
        return offset

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\0"

    def f64(self, values: Sequence[float]) -> list[int]:
        self._align(8)
        offsets = []
        for v in values:
            offsets.append(len(self.buf))
            self.buf += struct.pack("<d", float(v))
        return offsets

    def header(self, frame_id: str) -> tuple[int, int]:
        sec, nsec = self.u32(), self.u32()
        self.string(frame_id)
        return sec, nsec


class _Encoder:
    """Fills stamps (uint32 slots) and float64 slots into a copy of a template."""

    def __init__(self, layout: _Layout, sec: list[int], nsec: list[int], f64: list[int]):
        self.template = bytes(layout.buf)
        self._sec = np.array([o // 4 for o in sec], dtype=np.intp)
        self._nsec = np.array([o // 4 for o in nsec], dtype=np.intp)
        # float64 slots are 8-aligned from the end of the 4-byte encapsulation header
        self._f64 = np.array([(o - 4) // 8 for o in f64], dtype=np.intp)

    def _fill(self, stamp_ns: int, values: np.ndarray) -> bytes:
        buf = bytearray(self.template)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        words = np.frombuffer(buf, dtype="<u4", count=len(buf) // 4)
        words[self._sec] = sec
        words[self._nsec] = nsec
        if len(self._f64):
            doubles = np.frombuffer(buf, dtype="<f8", offset=4, count=(len(buf) - 4) // 8)
            doubles[self._f64] = values
        return bytes(buf)


class TfEncoder(_Encoder):
    """tf2_msgs/TFMessage of fixed (parent, child) frames: ``encode(stamp_ns, rows)`` with
    rows (frames, 7) = x, y, z, qx, qy, qz, qw of each child in its parent."""

    def __init__(self, frames: Sequence[tuple[str, str]]):
        lay = _Layout()
        lay.u32(len(frames))
        sec, nsec, f64 = [], [], []
        for parent, child in frames:
            s, n = lay.header(parent)
            sec.append(s)
            nsec.append(n)
            lay.string(child)
            f64 += lay.f64([0.0] * 3)          # translation
            f64 += lay.f64([0.0, 0.0, 0.0, 1.0])   # rotation
        self.count = len(frames)
        super().__init__(lay, sec, nsec, f64)

    def encode(self, stamp_ns: int, rows: np.ndarray) -> bytes:
        rows = np.asarray(rows, dtype=float)
        if rows.shape != (self.count, 7):
            raise ValueError(f"expected ({self.count}, 7) transform rows, got {rows.shape}")
        return self._fill(stamp_ns, rows.ravel())


class JointStateEncoder(_Encoder):
    """sensor_msgs/JointState of fixed joint names (frame id ''):
    ``encode(stamp_ns, positions, velocities, efforts)``."""

    def __init__(self, names: Sequence[str], frame_id: str = ""):
        lay = _Layout()
        sec, nsec = lay.header(frame_id)
        lay.u32(len(names))
        for name in names:
            lay.string(name)
        f64 = []
        for _ in range(3):                      # position, velocity, effort
            lay.u32(len(names))
            f64 += lay.f64([0.0] * len(names))
        self.count = len(names)
        super().__init__(lay, [sec], [nsec], f64)

    def encode(self, stamp_ns: int, positions, velocities, efforts) -> bytes:
        values = np.concatenate([np.asarray(a, dtype=float).ravel() for a in (positions, velocities, efforts)])
        if values.shape != (3 * self.count,):
            raise ValueError(f"expected {self.count} positions, velocities and efforts")
        return self._fill(stamp_ns, values)


class ImuEncoder(_Encoder):
    """sensor_msgs/Imu with constant covariances (row-major 3 x 3 each):
    ``encode(stamp_ns, orientation xyzw, angular_velocity, linear_acceleration)``."""

    def __init__(self, frame_id: str, orientation_covariance: Sequence[float],
                 angular_velocity_covariance: Sequence[float],
                 linear_acceleration_covariance: Sequence[float]):
        lay = _Layout()
        sec, nsec = lay.header(frame_id)
        f64 = lay.f64([0.0, 0.0, 0.0, 1.0])
        lay.f64(orientation_covariance)
        f64 += lay.f64([0.0] * 3)
        lay.f64(angular_velocity_covariance)
        f64 += lay.f64([0.0] * 3)
        lay.f64(linear_acceleration_covariance)
        super().__init__(lay, [sec], [nsec], f64)

    def encode(self, stamp_ns: int, orientation, angular_velocity, linear_acceleration) -> bytes:
        values = np.concatenate([np.asarray(orientation, dtype=float), np.asarray(angular_velocity, dtype=float),
                                 np.asarray(linear_acceleration, dtype=float)])
        return self._fill(stamp_ns, values)
