"""The robot's TF tree and joint states, read from the simulation: what ``/tf``,
``/tf_static`` and ``/joint_states`` carry (docs/visualisation.md).

The tree is the URDF's (:func:`fcp_gait_ros.sim.model.build_urdf`), parsed, so the frame
names are the URDF's link names and every joint's parent and child are the URDF's:

* ``odom -> trunk_1`` (the base link, the head trunk): the base pose PyBullet reports
  (the head trunk's link frame is its centre, see sim/model.py);
* one transform per movable joint (``pitch_i``, ``yaw_i``, ``leg_<S><i>_m1..m3``):
  parent link -> child link = the joint origin (a translation; every origin of the
  generated URDF has rpy 0) followed by the rotation of the joint angle about its axis,
  exactly what a URDF viewer computes from the joint positions;
* the fixed joints (``leg_<S><i>_tip_joint``) give ``/tf_static`` (they never move).

Rows are ``x, y, z, qx, qy, qz, qw`` (float64).  Only reads PyBullet state: a run that
publishes TF keeps its trajectory bit for bit.  No rclpy here.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pybullet as p

from fcp_gait_ros.sim.model import build_urdf

__all__ = ["UrdfJoint", "urdf_joints", "urdf_links", "root_link", "RobotFrames", "ODOM_FRAME"]

#: The world frame of every pose of the graph (docs/frames.md); TF's root.
ODOM_FRAME = "odom"


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF: its kind, links, origin translation and axis."""
    name: str
    kind: str                                   # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float] | None


def _floats(text: str | None, default: str = "0 0 0") -> tuple[float, float, float]:
    a, b, c = (float(v) for v in (text or default).split())
    return a, b, c


def urdf_joints(urdf: str) -> list[UrdfJoint]:
    """Every joint of the URDF text, in document order."""
    out = []
    for j in ET.fromstring(urdf).iter("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        kind = j.get("type")
        out.append(UrdfJoint(
            name=j.get("name"), kind=kind, parent=j.find("parent").get("link"),
            child=j.find("child").get("link"),
            xyz=_floats(origin.get("xyz") if origin is not None else None),
            rpy=_floats(origin.get("rpy") if origin is not None else None),
            axis=None if kind == "fixed" else _floats(axis.get("xyz") if axis is not None else None, "1 0 0")))
    return out


def urdf_links(urdf: str) -> list[str]:
    """Every link name of the URDF text, in document order."""
    return [link.get("name") for link in ET.fromstring(urdf).iter("link")]


def root_link(joints: list[UrdfJoint]) -> str:
    """The one link that is no joint's child."""
    children = {j.child for j in joints}
    roots = {j.parent for j in joints} - children
    if len(roots) != 1:
        raise ValueError(f"the URDF's joints do not form one tree (roots: {sorted(roots)})")
    return roots.pop()


class RobotFrames:
    """TF rows and joint states of the robot of a :class:`fcp_gait_ros.sim.physics.Simulation`.

    ``frames`` / ``static_frames``: (parent, child) of each row of :meth:`transforms` /
    :meth:`static_transforms`; ``joint_names``: the movable joints in the order of
    ``Simulation.joint_states()`` (motors in leg order m1..m3, then pitch_2, yaw_2, ...),
    which is the order of :meth:`joint_states`.
    """

    def __init__(self, sim, urdf: str | None = None):
        self.sim = sim
        self.urdf = urdf if urdf is not None else build_urdf(sim.cfg)
        joints = urdf_joints(self.urdf)
        self.root = root_link(joints)
        by_name = {j.name: j for j in joints}
        # the order of Simulation.joint_states(): RobotIndex.motor_joints + passive_joints
        self.joint_names = list(sim.robot.joint_names)
        movable = [by_name[n] for n in self.joint_names]
        for j in movable:
            if any(j.rpy) or j.kind not in ("revolute", "continuous"):
                raise ValueError(f"joint {j.name}: only revolute joints with rpy 0 are supported")
        fixed = [j for j in joints if j.kind == "fixed"]
        if len(movable) + len(fixed) != len(joints):
            raise ValueError("the URDF has joints the simulation does not report")
        self.frames = [(ODOM_FRAME, self.root)] + [(j.parent, j.child) for j in movable]
        self.static_frames = [(j.parent, j.child) for j in fixed]
        self._origins = np.array([j.xyz for j in movable], dtype=float)
        axes = np.array([j.axis for j in movable], dtype=float)
        self._axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        self._static = np.array([list(j.xyz) + list(_rpy_quaternion(j.rpy)) for j in fixed], dtype=float)

    def base_pose(self) -> np.ndarray:
        """(7,) pose of the base link (``trunk_1``) in ``odom``."""
        pos, orn = p.getBasePositionAndOrientation(self.sim.robot.body, physicsClientId=self.sim.client)
        return np.array(list(pos) + list(orn), dtype=float)

    def transforms(self, q: np.ndarray | None = None) -> np.ndarray:
        """(1 + movable joints, 7): odom -> root, then each movable joint's parent -> child
        at the joint angles ``q`` (default: the simulation's current ones)."""
        if q is None:
            q, _ = self.sim.joint_states()
        half = 0.5 * np.asarray(q, dtype=float)
        out = np.empty((len(self.frames), 7))
        out[0] = self.base_pose()
        out[1:, :3] = self._origins
        out[1:, 3:6] = self._axes * np.sin(half)[:, None]
        out[1:, 6] = np.cos(half)
        return out

    def static_transforms(self) -> np.ndarray:
        """(fixed joints, 7): each fixed joint's parent -> child."""
        return self._static.copy()

    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions [rad], velocities [rad/s], efforts [N m]) in ``joint_names`` order.
        The efforts are the torques applied during the last physics step (eq. (1) on the
        motors, the spring-dampers on the intersegment joints; zero before the first step)."""
        q, v = self.sim.joint_states()
        return q, v, self.sim.applied_torques()


def _rpy_quaternion(rpy) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of URDF roll-pitch-yaw (fixed axes x, y, z)."""
    r, pt, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(pt), np.sin(pt), np.cos(y), np.sin(y)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
