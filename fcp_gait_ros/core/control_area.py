"""Control area A_i and its split into Areas 1, 2 and 3 (section II, Fig. 3).

A_i is a cuboid of L_x x L_y x L_z fixed in the leg frame C_i^s (it moves with the
trunk).  Reading (docs/paper-notes.md, "Control area"): it spans
x in [-L_x/2, L_x/2] (so P_target = (+-L_x/2, Y_tgt, L_z/2) lies on its rear face),
z in [-L_z/2, L_z/2] (so P_target lies on its rear bottom edge and P_up, at z = -Z_up,
in its upper half) and y from the trunk's side face, y_min = trunk width/2 - W, outward
over L_y.  (z in [-Z_up, L_z - Z_up], which would put P_up exactly on the top face, does
not fit the reach of Table I's links: its far bottom corners are 0.521 m from motor 2.)

Area 1 of leg i is the part of A_i inside A_{i-1}, Area 3 the part inside A_{i+1},
Area 2 the rest; the transforms between neighbouring frames use the intersegment yaw and
pitch (eq. (2) without the relay offset).  The first leg has no Area 1, the end leg no
Area 3.  No rclpy or pybullet here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fcp_gait_ros.core import kinematics
from fcp_gait_ros.core.frames import Side, backward_sign, fore_to_leg

__all__ = ["Cuboid", "control_area", "fore_tip_in_area1", "clamp_to_area", "unreachable_corners"]


@dataclass(frozen=True)
class Cuboid:
    """Axis-aligned box in a leg frame: lower and upper corners [m]."""
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def contains(self, p) -> bool:
        """True if p lies in the box (faces included)."""
        return all(lo <= float(v) <= hi for v, lo, hi in zip(p, self.lower, self.upper))

    def corners(self) -> list[tuple[float, float, float]]:
        return [(x, y, z) for x in (self.lower[0], self.upper[0])
                for y in (self.lower[1], self.upper[1])
                for z in (self.lower[2], self.upper[2])]


def control_area(cfg) -> Cuboid:
    """A_i in C_i^s (the same box for left and right legs: it is symmetric in x)."""
    area, robot = cfg.gait.control_area, cfg.robot
    y_min = robot.trunk.width_m / 2.0 - robot.half_width_m
    return Cuboid((-area.lx_m / 2.0, y_min, -area.lz_m / 2.0),
                  (area.lx_m / 2.0, y_min + area.ly_m, area.lz_m / 2.0))


def fore_tip_in_area1(cfg, fore_tip, yaw: float, pitch: float, side: Side) -> bool:
    """Guard of the middle and end legs' 2 -> 3 transition (section IV.A).

    ``fore_tip`` is P_{i-1} in C_{i-1}^s.  Reading (docs/paper-notes.md): the fore tip
    "has entered Area 1 of leg i" once, transformed into C_i^s, it has passed the front
    face of A_i (as a tip sphere).  A stance tip moves backward relative to the trunks,
    so it comes into A_i through Area 1; but when leg i reaches P_up late, the tip may
    already be further back -- even dragged behind A_i by the other legs, since eq. (5)
    lets a leg pull back by at most Delta_i -- and must still count: waiting for it to
    *be* in the overlap then deadlocks the gait.
    """
    w, l = cfg.robot.half_width_m, cfg.robot.joint_offset_m
    p = fore_to_leg(fore_tip, yaw, pitch, side, w, l)
    front_face = -cfg.gait.control_area.lx_m / 2.0
    return backward_sign(side) * float(p[0]) >= front_face - cfg.robot.tip.radius_m


def clamp_to_area(cfg, p) -> np.ndarray:
    """The point of A_i nearest to p: where a new contact point may be made."""
    box = control_area(cfg)
    return np.clip(np.asarray(p, dtype=float), box.lower, box.upper)


def unreachable_corners(cfg) -> list[tuple[float, float, float]]:
    """Corners of A_i the leg cannot reach within its joint limits (empty when it fits)."""
    geom = kinematics.LegGeometry.from_robot(cfg.robot)
    bad = []
    for side in Side:
        for corner in control_area(cfg).corners():
            if kinematics.inverse(geom, corner, side).clamped:
                bad.append(corner)
    return bad
