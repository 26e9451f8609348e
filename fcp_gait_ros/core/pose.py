"""Rigid poses with unit quaternions (x, y, z, w), the convention of geometry_msgs/Pose.

No rclpy or pybullet here.
"""
from __future__ import annotations

import math

import numpy as np

from fcp_gait_ros.core.linalg import matvec, matvec_t

__all__ = ["quat_to_matrix", "yaw_of", "trunk_to_world", "world_to_trunk", "wrap_angle"]


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def yaw_of(q) -> float:
    """Heading [rad] of a frame with quaternion q: the angle of its x axis in the xy plane."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def trunk_to_world(p, position, orientation) -> np.ndarray:
    """A point of a trunk frame expressed in the world (odom) frame."""
    return matvec(quat_to_matrix(orientation), p) + np.asarray(position, dtype=float)


def world_to_trunk(p, position, orientation) -> np.ndarray:
    """A world (odom) point expressed in a trunk frame."""
    return matvec_t(quat_to_matrix(orientation), np.asarray(p, dtype=float) - np.asarray(position, dtype=float))


def wrap_angle(a: float) -> float:
    """a wrapped into (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))
