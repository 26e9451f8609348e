"""The fall criterion, shared by the simulator's check (``sim.run``, from PyBullet's
contact points) and the bag's estimate (``bag.summary``, from the recorded trunk poses).

A trunk **lies** on the terrain when it touches it along its length: its contact points
are at least :data:`LYING_SPREAD` of its depth apart along its x axis (flat on its belly,
or tipped onto a side).  Touching along one line across it, it **leans** (its nose on a
tread it climbs onto, its belly on a box's edge), carried by its legs and neighbours: not
a fall.  A trunk that lies for :data:`FALL_CONTACT_S` without a break has fallen.  No
pybullet.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from fcp_gait_ros.core.pose import quat_to_matrix

__all__ = ["FALL_CONTACT_S", "LYING_SPREAD", "contact_spread", "lies", "z_axis_down", "upside_down"]

#: A trunk lying on the terrain for this long without a break has fallen [s]; shorter
#: touches are counted, not a fall.
FALL_CONTACT_S = 0.5
#: Lying: contact points at least this fraction of the trunk's depth apart along it (flat
#: on its belly: 1); closer, the trunk leans on one line across it.
LYING_SPREAD = 0.5


def contact_spread(pose: Sequence[float], points: Iterable[Sequence[float]]) -> float:
    """Extent [m] of the world ``points`` along the x axis of the trunk at ``pose``
    (x y z qx qy qz qw); 0 for one point."""
    pose = np.asarray(pose, dtype=np.float64)
    x_axis = quat_to_matrix(pose[3:])[:, 0]
    along = [float(np.dot(np.asarray(p, dtype=np.float64) - pose[:3], x_axis)) for p in points]
    return max(along) - min(along) if along else 0.0


def lies(spread_m, depth_m: float):
    """Whether contact points ``spread_m`` apart along a trunk ``depth_m`` deep lie it down
    (a float, or an array of spreads elementwise)."""
    return spread_m >= LYING_SPREAD * depth_m


def z_axis_down(rotations):
    """Whether a trunk with rotation matrix ``rotations`` (..., 3, 3: one, or an array of
    them elementwise) is upside down: its z axis points below the horizon."""
    return np.asarray(rotations)[..., 2, 2] < 0.0


def upside_down(poses: Sequence[Sequence[float]]) -> list[int]:
    """Segments (1-based) whose trunk, at ``poses`` (x, y, z, quaternion x, y, z, w per
    trunk), is upside down (:func:`z_axis_down`)."""
    return [i + 1 for i, pose in enumerate(poses) if z_axis_down(quat_to_matrix(pose[3:7]))]
