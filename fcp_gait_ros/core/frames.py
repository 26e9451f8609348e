"""Leg frames C_i^s, trunk frames and the intersegment transform (section II, eq. (2)-(4)).

Frames (docs/paper-notes.md, "Leg frames"):

* Trunk frame B_i (REP 103): origin at the centre of trunk i, x forward (towards the
  head, segment 1), y left, z up.
* Leg frame C_i^s: origin at the start of Link 1, at (0, +-W, 0) in B_i; y points
  outward, z points down and x = y cross z.  So x points *backward* on the left legs and
  *forward* on the right legs: that is the frame in which section III's P_up = (+-X_up,
  Y_up, -Z_up), P_target = (+-L_x/2, Y_tgt, L_z/2) and the End line x = +-X_end all lie
  behind the leg, and both frames are right-handed.  ``backward_sign(side)`` (+1 left,
  -1 right) is the sign of "backward" along x.
* Intersegment angles: phi_i (yaw) and psi_i (pitch) of the joint between trunk i-1 and
  trunk i, defined by R_{i<-i-1} = R1(phi_i) R2^s(psi_i) in leg axes (eq. (3)): phi_i > 0
  when the fore trunk is turned to the right of trunk i (seen from above), psi_i > 0 when
  it is pitched nose-down relative to trunk i.

No rclpy or pybullet here.
"""
from __future__ import annotations

import math
from enum import Enum

import numpy as np

from fcp_gait_ros.core.linalg import matmul, matvec

__all__ = [
    "Side", "backward_sign", "leg_axes", "leg_origin", "leg_name",
    "rot_y", "rot_z",
    "intersegment_rotation_trunk", "intersegment_rotation_leg",
    "fore_to_leg",
]


class Side(str, Enum):
    """Side of a leg: left (l) or right (r) of the trunk."""
    LEFT = "L"
    RIGHT = "R"

    @property
    def other(self) -> Side:
        return Side.RIGHT if self is Side.LEFT else Side.LEFT

    @property
    def index(self) -> int:
        """0 for left, 1 for right (the message constants SIDE_LEFT / SIDE_RIGHT)."""
        return 0 if self is Side.LEFT else 1

    @classmethod
    def from_index(cls, index: int) -> Side:
        if index not in (0, 1):
            raise ValueError(f"side index must be 0 (left) or 1 (right), got {index!r}")
        return cls.LEFT if index == 0 else cls.RIGHT


def backward_sign(side: Side) -> float:
    """+1 on the left legs, -1 on the right legs: the sign of "backward" along x of C_i^s."""
    return 1.0 if side is Side.LEFT else -1.0


def leg_name(segment: int, side: Side) -> str:
    """``leg_L3`` for the left leg of segment 3."""
    return f"leg_{side.value}{segment}"


def leg_axes(side: Side) -> np.ndarray:
    """M_s: the columns are the x, y, z axes of C_i^s expressed in the trunk frame B_i."""
    if side is Side.LEFT:
        return np.diag([-1.0, 1.0, -1.0])
    return np.diag([1.0, -1.0, -1.0])


def leg_origin(side: Side, half_width: float) -> np.ndarray:
    """Origin of C_i^s in B_i: (0, +-W, 0)."""
    return np.array([0.0, half_width if side is Side.LEFT else -half_width, 0.0])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def intersegment_rotation_trunk(yaw: float, pitch: float) -> np.ndarray:
    """R_{i<-i-1} in trunk axes: the columns are trunk i-1's axes in B_i.

    Equal to R_z(-phi) R_y(psi) in B_i for the phi, psi of eq. (3) (z up there, down in C_i).
    """
    return matmul(rot_z(-yaw), rot_y(pitch))


def intersegment_rotation_leg(yaw: float, pitch: float, side: Side) -> np.ndarray:
    """R1(phi_i) R2^s(psi_i) of eq. (3), in leg axes (the double sign read as (r, l))."""
    return matmul(rot_z(yaw), rot_y(pitch if side is Side.LEFT else -pitch))


def fore_to_leg(point_fore: np.ndarray, yaw: float, pitch: float, side: Side,
                half_width: float, joint_offset: float) -> np.ndarray:
    """A point given in the fore leg's frame C_{i-1}^s, expressed in C_i^s (rigid transform).

    This is eq. (2) without the 2R relay offset: R1 R2 (p + (-+L, W, 0)) + (-+L, -W, 0).
    """
    sigma = backward_sign(side)
    p = np.asarray(point_fore, dtype=float)
    w = np.array([p[0] - sigma * joint_offset, p[1] + half_width, p[2]])
    b = np.array([-sigma * joint_offset, -half_width, 0.0])
    return matvec(intersegment_rotation_leg(yaw, pitch, side), w) + b
