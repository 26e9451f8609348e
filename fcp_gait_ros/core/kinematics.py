"""Forward and inverse kinematics of the 3-link leg in its frame C_i^s (Fig. 2, Table I).

Joint layout (docs/kinematics.md):

* motor 1 (hip yaw) at the origin of C_i^s, axis z of C_i^s; Link 1 (coxa, l1) is
  horizontal.  theta_1 = 0 points Link 1 straight outward (+y); theta_1 > 0 swings the
  leg forward on either side.
* motor 2 (femur pitch) at the end of Link 1, motor 3 (knee pitch) at the end of Link 2;
  both axes horizontal and perpendicular to Link 1.  theta_2 is the elevation of Link 2
  above the horizontal (> 0 lifts it), theta_2 + theta_3 the elevation of Link 3
  (theta_3 <= 0 bends the knee down).  The tip is the centre of the tip sphere, l3 from
  motor 3.

The right leg is the mirror image of the left leg: the same joint angles give the same
pose with x negated, which is why section III's coordinates carry +- on x only.

:func:`inverse` never raises and never returns NaN: an unreachable target is clamped
to the reachable set (and to the joint limits) and flagged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcp_gait_ros.core.frames import Side, backward_sign

__all__ = ["LegGeometry", "IkResult", "forward", "inverse"]


@dataclass(frozen=True)
class LegGeometry:
    """Link lengths [m] and joint limits [rad] of one leg."""
    l1: float
    l2: float
    l3: float
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    @classmethod
    def from_robot(cls, robot) -> LegGeometry:
        l1, l2, l3 = robot.link_lengths
        return cls(l1, l2, l3, tuple(robot.joint_lower_rad), tuple(robot.joint_upper_rad))


@dataclass(frozen=True)
class IkResult:
    """Joint angles for a target tip position, and whether the target had to be clamped."""
    angles: tuple[float, float, float]
    clamped: bool


#: Targets further than this are shrunk toward the leg origin first (they are clamped anyway).
_HUGE_M = 1e100


def forward(geom: LegGeometry, angles, side: Side) -> np.ndarray:
    """Tip position in C_i^s for motor angles (theta_1, theta_2, theta_3)."""
    t1, t2, t3 = angles
    radial = geom.l1 + geom.l2 * math.cos(t2) + geom.l3 * math.cos(t2 + t3)
    up = geom.l2 * math.sin(t2) + geom.l3 * math.sin(t2 + t3)
    x_back = -math.sin(t1) * radial          # canonical frame: +x = backward
    return np.array([backward_sign(side) * x_back, math.cos(t1) * radial, -up])


def inverse(geom: LegGeometry, target, side: Side, previous_yaw: float = 0.0,
            yaw_hold_radius: float = 0.0) -> IkResult:
    """Motor angles placing the tip at ``target`` (C_i^s), knee up.

    Out-of-reach targets and targets beyond the joint limits are clamped; ``clamped``
    tells the caller.  ``previous_yaw`` is kept when the target lies on the yaw axis, or
    within ``yaw_hold_radius`` [m] of it: there the yaw that reaches the target swings by
    up to pi for a millimetre of the target's motion.
    """
    x, y, z = (float(v) for v in target)
    clamped = False
    if not math.isfinite(previous_yaw):    # a NaN joint reading must not come back as an angle
        previous_yaw = 0.0
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return IkResult(_clip((previous_yaw, 0.0, -1.0), geom)[0], True)
    big = max(abs(x), abs(y), abs(z))
    if big > _HUGE_M:                      # shrink along its direction: no overflow to inf * 0
        x, y, z = (v / big * _HUGE_M for v in (x, y, z))
    x_back = backward_sign(side) * x
    horizontal = math.hypot(x_back, y)
    t1 = math.atan2(-x_back, y) if horizontal > max(yaw_hold_radius, 1e-9) else previous_yaw
    lo, hi = geom.lower[0], geom.upper[0]
    if not lo <= t1 <= hi:
        t1 = min(max(t1, lo), hi)
        clamped = True
    # Distance along Link 1's direction (may be < l1 or negative when the yaw is clamped).
    radial = -math.sin(t1) * x_back + math.cos(t1) * y
    rho, up = radial - geom.l1, -z
    reach_max, reach_min = geom.l2 + geom.l3, abs(geom.l2 - geom.l3)
    dist = math.hypot(rho, up)
    if dist > reach_max or dist < reach_min:
        clamped = True
        scale = (reach_max if dist > reach_max else reach_min) / max(dist, 1e-12)
        rho, up = (rho * scale, up * scale) if dist > 1e-12 else (reach_min, 0.0)
    cos_knee = (rho * rho + up * up - geom.l2 ** 2 - geom.l3 ** 2) / (2.0 * geom.l2 * geom.l3)
    t3 = -math.acos(min(1.0, max(-1.0, cos_knee)))
    t2 = math.atan2(up, rho) - math.atan2(geom.l3 * math.sin(t3), geom.l2 + geom.l3 * math.cos(t3))
    if t2 > math.pi:                       # the difference of two atan2 spans (-2 pi, 2 pi)
        t2 -= 2.0 * math.pi
    elif t2 <= -math.pi:
        t2 += 2.0 * math.pi
    angles, limited = _clip((t1, t2, t3), geom)
    return IkResult(angles, clamped or limited)


def _clip(angles, geom: LegGeometry) -> tuple[tuple[float, float, float], bool]:
    out = tuple(min(max(a, lo), hi) for a, lo, hi in zip(angles, geom.lower, geom.upper))
    changed = any(abs(a - b) > 1e-12 for a, b in zip(angles, out))
    return out, changed
