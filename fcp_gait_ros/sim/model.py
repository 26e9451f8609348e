"""The centipede robot of Table I as a URDF generated from :class:`FcpConfig`.

Structure (docs/simulation.md, "Model"):

* The base link is ``trunk_1`` (the head, at +x); its link frame is the trunk centre,
  axes of the trunk frame B_1 (x forward, y left, z up).
* Trunk i >= 2 hangs from trunk i-1 through ``pitch_i`` (revolute, axis -y, at the joint
  centre L behind trunk i-1's centre), a small intermediate link ``interseg_i`` and
  ``yaw_i`` (revolute, axis +z, same point).  With these axes the joint positions are
  exactly the paper's angles of frames.py: q(pitch_i) = psi_i (> 0: fore trunk nose-down),
  q(yaw_i) = phi_i (> 0: fore trunk turned right); R_{i-1<-i} = R_y(-psi) R_z(phi).
  The link frame of trunk i (i >= 2) lies at that joint centre; its centre of mass (and
  the pose we report) is L behind it.
* Each trunk carries two legs ``leg_<S><i>``: joints ``leg_L3_m1`` (hip yaw, at the leg
  origin (0, +-W, 0) of B_i), ``_m2``, ``_m3`` (pitch) and links ``_link1.._link3``
  plus a fixed ``_tip`` sphere link, laid out so that kinematics.forward(theta) is the
  tip centre in C_i^s (left: m1 axis -z_B, m2/m3 axis +x_B of the yawed link; right:
  m1 axis +z_B, m2/m3 axis -x_B; every link extends along +-y at zero angles).

Two structures of the same robot (``sim.structure``, docs/simulation.md "Structure"):

* ``chain``: the whole robot is one multibody, as above (10N - 2 links; PyBullet's state
  queries hold fewer than 128 links, so N <= 12).
* ``segments``: one multibody per segment (:func:`build_segment_urdf`): base ``trunk_i``
  with its two legs and, for i < N, the joint to the next trunk ``pitch_{i+1}`` ->
  ``interseg_{i+1}`` -> ``yaw_{i+1}`` -> ``mount_{i+1}``, exactly the chain's joints;
  ``mount_{i+1}`` stands for trunk i+1's joint frame and is held to trunk i+1 by a fixed
  constraint.  Same joint names, axes, angles and Table I masses; the chain's
  intersegment link mass is split between ``interseg`` and ``mount``, so the total mass
  is the same.  Any N.

The URDF route (rather than createMultiBody) gives every joint and link a name PyBullet
reports back, inertias written explicitly (loaded with URDF_USE_INERTIA_FROM_FILE) and a
text a reviewer can dump and read (``python -m fcp_gait_ros.sim.model``).
No rclpy here; pybullet only in :func:`load_robot`.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field

from fcp_gait_ros.core.errors import ConfigError
from fcp_gait_ros.core.frames import Side, leg_name

__all__ = ["INTERSEGMENT_LINK_MASS_KG", "INTERSEGMENT_LINK_INERTIA_KGM2", "LegJoints",
           "RobotIndex", "build_urdf", "build_segment_urdf", "load_robot", "box_inertia", "sphere_inertia",
           "leg_order", "total_mass", "STRUCTURES", "CONSTRAINT_MAX_FORCE_N", "align_segments"]

from fcp_gait_ros.core.body_mass import INTERSEGMENT_LINK_MASS_KG, total_mass  # noqa: E402  (pure; re-exported)

#: The link between the pitch and yaw joint of an intersegment joint (not in Table I).
#: Featherstone needs a body there; with too little inertia the explicit spring-damper
#: torques diverge (docs/simulation.md).  Its mass is extra to Table I.  1e-3 kg m^2
#: stands still but not walking: with every tip in contact and the legs stretched back,
#: the explicit d_p/d_y dampers of Table II and the legs' K_d excite a mode alternating
#: between segments that grows until the robot bounces off the ground (measured: all 20
#: contacts lost at t = 2.2 s of stance-only propulsion); 1e-2 kg m^2 is stable.
INTERSEGMENT_LINK_INERTIA_KGM2 = 1e-2

#: The values of ``sim.structure``.
STRUCTURES = ("chain", "segments")
#: The fixed constraints of the ``segments`` structure may apply up to this force [N]
#: (PyBullet's default for a user constraint is 500 N, less than the robot's weight;
#: this one never binds).
CONSTRAINT_MAX_FORCE_N = 1e6


def box_inertia(mass: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    """Principal inertia (Ixx, Iyy, Izz) of a solid box of edges sx, sy, sz about its centre."""
    return (mass * (sy * sy + sz * sz) / 12.0,
            mass * (sx * sx + sz * sz) / 12.0,
            mass * (sx * sx + sy * sy) / 12.0)


def sphere_inertia(mass: float, radius: float) -> float:
    return 0.4 * mass * radius * radius


def leg_order(segments: int) -> list[tuple[int, Side]]:
    """[(1, L), (1, R), (2, L), ..., (N, R)]: the order of every per-leg list."""
    return [(i, s) for i in range(1, segments + 1) for s in (Side.LEFT, Side.RIGHT)]


def _f(v: float) -> str:
    return repr(float(v))


def _vec(*v: float) -> str:
    return " ".join(_f(x) for x in v)


def _inertial(mass: float, inertia: tuple[float, float, float], xyz=(0.0, 0.0, 0.0)) -> str:
    ixx, iyy, izz = inertia
    return (f'    <inertial><origin xyz="{_vec(*xyz)}" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
            f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/></inertial>\n')


def _box_geom(size, xyz, rgba: str | None) -> str:
    geom = f'<origin xyz="{_vec(*xyz)}" rpy="0 0 0"/><geometry><box size="{_vec(*size)}"/></geometry>'
    material = f'<material name="m{rgba.replace(" ", "_")}"><color rgba="{rgba}"/></material>'
    visual = f"    <visual>{geom}{material}</visual>\n" if rgba else ""
    return visual + f'    <collision>{geom}</collision>\n'


def _link(name: str, body: str) -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz, axis=None,
           limits: tuple[float, float] | None = None) -> str:
    s = f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>' \
        f'<origin xyz="{_vec(*xyz)}" rpy="0 0 0"/>'
    if axis is not None:
        s += f'<axis xyz="{_vec(*axis)}"/>'
    if limits is not None:
        # effort/velocity are informational: motors are driven by explicit torques.
        s += f'<limit lower="{_f(limits[0])}" upper="{_f(limits[1])}" effort="1000" velocity="100"/>'
        s += '<dynamics damping="0" friction="0"/>'
    return s + '</joint>\n'


def build_urdf(cfg, name: str = "fcp_centipede") -> str:
    """URDF text of the N-segment robot of ``cfg.robot`` (see the module docstring)."""
    r = cfg.robot
    n = r.segments
    big_l, _w = r.joint_offset_m, r.half_width_m
    tr = r.trunk
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">\n']
    for i in range(1, n + 1):
        trunk = f"trunk_{i}"
        cx = 0.0 if i == 1 else -big_l          # trunk centre in its link frame
        trunk_inertia = box_inertia(tr.mass_kg, tr.depth_m, tr.width_m, tr.height_m)
        parts.append(_link(trunk, _inertial(tr.mass_kg, trunk_inertia, (cx, 0, 0))
                           + _box_geom((tr.depth_m, tr.width_m, tr.height_m), (cx, 0, 0), "0.75 0.75 0.8 1")))
        if i >= 2:
            fore = f"trunk_{i - 1}"
            fx = 0.0 if i == 2 else -big_l       # centre of the fore trunk in its link frame
            inter = f"interseg_{i}"
            m, j = INTERSEGMENT_LINK_MASS_KG, INTERSEGMENT_LINK_INERTIA_KGM2
            parts.append(_link(inter, _inertial(m, (j, j, j))))
            lim_p, lim_y = r.intersegment.pitch_limit_rad, r.intersegment.yaw_limit_rad
            parts.append(_joint(f"pitch_{i}", "revolute", fore, inter, (fx - big_l, 0, 0), (0, -1, 0), (-lim_p, lim_p)))
            parts.append(_joint(f"yaw_{i}", "revolute", inter, trunk, (0, 0, 0), (0, 0, 1), (-lim_y, lim_y)))
        for side in (Side.LEFT, Side.RIGHT):
            parts.append(_leg_urdf(cfg, i, side, trunk, cx))
    parts.append("</robot>\n")
    return "".join(parts)


def build_segment_urdf(cfg, segment: int) -> str:
    """URDF text of segment ``segment``'s own multibody in the ``segments`` structure (module
    docstring): base ``trunk_i`` (link frame = trunk centre), its legs, and for i < N the
    joint to trunk i+1 ending in ``mount_{i+1}`` (trunk i+1's joint frame)."""
    r = cfg.robot
    n, i = r.segments, segment
    big_l, tr = r.joint_offset_m, r.trunk
    trunk = f"trunk_{i}"
    parts = [f'<?xml version="1.0"?>\n<robot name="fcp_segment_{i}">\n']
    trunk_inertia = box_inertia(tr.mass_kg, tr.depth_m, tr.width_m, tr.height_m)
    parts.append(_link(trunk, _inertial(tr.mass_kg, trunk_inertia)
                       + _box_geom((tr.depth_m, tr.width_m, tr.height_m), (0, 0, 0), "0.75 0.75 0.8 1")))
    for side in (Side.LEFT, Side.RIGHT):
        parts.append(_leg_urdf(cfg, i, side, trunk, 0.0))
    if i < n:
        inter, mount = f"interseg_{i + 1}", f"mount_{i + 1}"
        m, j = INTERSEGMENT_LINK_MASS_KG / 2.0, INTERSEGMENT_LINK_INERTIA_KGM2
        parts.append(_link(inter, _inertial(m, (j, j, j))))
        parts.append(_link(mount, _inertial(m, (j, j, j))))
        lim_p, lim_y = r.intersegment.pitch_limit_rad, r.intersegment.yaw_limit_rad
        parts.append(_joint(f"pitch_{i + 1}", "revolute", trunk, inter, (-big_l, 0, 0), (0, -1, 0), (-lim_p, lim_p)))
        parts.append(_joint(f"yaw_{i + 1}", "revolute", inter, mount, (0, 0, 0), (0, 0, 1), (-lim_y, lim_y)))
    parts.append("</robot>\n")
    return "".join(parts)


def _leg_urdf(cfg, segment: int, side: Side, trunk: str, cx: float) -> str:
    r = cfg.robot
    leg = leg_name(segment, side)
    sy = 1.0 if side is Side.LEFT else -1.0     # outward along y_B
    lo, hi = r.joint_lower_rad, r.joint_upper_rad
    yaw_axis = (0, 0, -sy)                       # left: -z_B, right: +z_B (theta_1 > 0 = forward)
    pitch_axis = (sy, 0, 0)                      # left: +x_B, right: -x_B (theta_2 > 0 = lift)
    out = []
    links = (r.link1, r.link2, r.link3)
    colours = ("0.2 0.4 0.8 1", "0.2 0.6 0.8 1", "0.3 0.8 0.6 1")
    parent, origin = trunk, (cx, sy * r.half_width_m, 0.0)
    for k, (box, rgba) in enumerate(zip(links, colours), start=1):
        link = f"{leg}_link{k}"
        size = (box.width_m, box.length_m, box.height_m)
        centre = (0.0, sy * box.length_m / 2.0, 0.0)
        out.append(_link(link, _inertial(box.mass_kg, box_inertia(box.mass_kg, *size), centre)
                         + _box_geom(size, centre, rgba)))
        out.append(_joint(f"{leg}_m{k}", "revolute", parent, link, origin,
                          yaw_axis if k == 1 else pitch_axis, (lo[k - 1], hi[k - 1])))
        parent, origin = link, (0.0, sy * box.length_m, 0.0)
    tip = f"{leg}_tip"
    rad, m = r.tip.radius_m, r.tip.mass_kg
    i_s = sphere_inertia(m, rad)
    geom = f'<origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="{_f(rad)}"/></geometry>'
    out.append(_link(tip, _inertial(m, (i_s, i_s, i_s))
                     + f'    <visual>{geom}<material name="tip"><color rgba="0.1 0.1 0.1 1"/></material></visual>\n'
                     + f'    <collision>{geom}</collision>\n'))
    out.append(_joint(f"{leg}_tip_joint", "fixed", parent, tip, origin))
    return "".join(out)


# --------------------------------------------------------------------------- loading

@dataclass(frozen=True)
class LegJoints:
    """PyBullet indices of one leg: motors m1..m3 (= link1..3) and the tip link, in ``body``."""
    segment: int
    side: Side
    motors: tuple[int, int, int]
    tip: int
    body: int = -1


@dataclass
class RobotIndex:
    """Name -> index maps of a loaded robot and the per-leg / per-joint index lists.

    Joint and link indices are those of the body the joint or link belongs to
    (``body_of``); with the ``chain`` structure that is always ``body``."""
    body: int                           # the head's body: trunk_1 is its base
    segments: int
    joint_index: dict[str, int]
    link_index: dict[str, int]          # link name -> link index (-1 = the body's base)
    legs: list[LegJoints]               # leg_order(N)
    trunks: list[int]                   # link index of trunk_1..N (-1 for a base)
    pitch: list[int]                    # joint index of pitch_2..N
    yaw: list[int]                      # joint index of yaw_2..N
    motor_joints: list[int] = field(default_factory=list)   # every motor, in leg order, m1..m3
    passive_joints: list[int] = field(default_factory=list)  # pitch_2, yaw_2, pitch_3, ...
    tip_links: frozenset = frozenset()
    structure: str = "chain"
    bodies: tuple[int, ...] = ()        # every multibody of the robot, segment order
    body_of: dict[str, int] = field(default_factory=dict)   # joint or link name -> its body
    trunk_bodies: list[int] = field(default_factory=list)   # body of trunk_1..N
    constraints: list[int] = field(default_factory=list)    # the fixed constraints (segments)
    joint_offset_m: float = 0.0                             # L: trunk centre to joint centre

    @property
    def joint_names(self) -> list[str]:
        """Names of the motors (leg order, m1..m3) and passive joints (pitch_2, yaw_2, ...):
        the order of ``Simulation.joint_states()``."""
        names = [f"{leg_name(leg.segment, leg.side)}_m{k}" for leg in self.legs for k in (1, 2, 3)]
        return names + [f"{kind}_{i}" for i in range(2, self.segments + 1) for kind in ("pitch", "yaw")]

    def joints(self) -> list[tuple[int, int]]:
        """(body, joint index) of every joint in ``joint_names`` order."""
        return [(self.body_of[name], self.joint_index[name]) for name in self.joint_names]


def link_count(segments: int) -> int:
    """Links of the robot's one PyBullet body: per segment a trunk, the pitch and yaw links
    of the joint to the fore trunk (not on the first) and 2 x (3 links + tip): 10 N - 2."""
    return 10 * segments - 2


#: PyBullet's state queries of a body hold fewer than 128 links (B3_MAX_NUM_LINKS...):
#: N = 13 (128 links) fails in getBasePositionAndOrientation, N = 12 (118) works (measured).
PYBULLET_MAX_LINKS = 127
MAX_SEGMENTS = max(n for n in range(3, 100) if link_count(n) <= PYBULLET_MAX_LINKS)


def check_segments(cfg) -> None:
    """ConfigError naming robot.segments if the simulator's structure cannot hold that many
    segments (the ``chain``: one PyBullet body of at most :data:`PYBULLET_MAX_LINKS` links)."""
    n = cfg.robot.segments
    if cfg.sim.structure == "chain" and n > MAX_SEGMENTS:
        raise ConfigError("simulator", "robot.segments",
                          f"{n} segments are {link_count(n)} links in one PyBullet body; PyBullet "
                          f"holds at most {PYBULLET_MAX_LINKS}, so sim.structure 'chain' takes N <= {MAX_SEGMENTS} "
                          "(sim.structure 'segments' takes any N; the kinematic harness fcp-verify too)")


def _load_urdf_text(p, client, text: str, position, orientation) -> int:
    fd, path = tempfile.mkstemp(prefix="fcp_centipede_", suffix=".urdf")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        flags = p.URDF_USE_INERTIA_FROM_FILE      # no self-collision: see docs/simulation.md
        return p.loadURDF(path, basePosition=list(position), baseOrientation=list(orientation),
                          useFixedBase=False, flags=flags, physicsClientId=client)
    finally:
        os.unlink(path)


def load_robot(client, cfg, position, orientation=(0.0, 0.0, 0.0, 1.0)) -> RobotIndex:
    """Load the robot of ``cfg.sim.structure`` into ``client`` and index its joints.

    ``position`` / ``orientation``: the pose of trunk_1's centre.  ConfigError (key
    ``robot.segments``) when the structure cannot hold that many segments.
    """
    # PyBullet only to load: launch/, bench/ and campaign/ import this module (check_segments) without it
    import pybullet as p
    check_segments(cfg)
    n = cfg.robot.segments
    if cfg.sim.structure == "chain":
        bodies = [_load_urdf_text(p, client, build_urdf(cfg), position, orientation)]
    else:
        rot = p.getMatrixFromQuaternion(list(orientation))
        spacing = 2.0 * cfg.robot.joint_offset_m           # trunk centres are 2L apart
        bodies = []
        for i in range(1, n + 1):
            dx = -(i - 1) * spacing                          # along the trunk's own x
            pos = [position[k] + rot[3 * k] * dx for k in range(3)]
            bodies.append(_load_urdf_text(p, client, build_segment_urdf(cfg, i), pos, orientation))
    joint_index, link_index, body_of = {}, {}, {}
    for b in bodies:
        base = p.getBodyInfo(b, physicsClientId=client)[0].decode()
        link_index[base], body_of[base] = -1, b
        for j in range(p.getNumJoints(b, physicsClientId=client)):
            info = p.getJointInfo(b, j, physicsClientId=client)
            joint_index[info[1].decode()] = j
            link_index[info[12].decode()] = j
            body_of[info[1].decode()] = body_of[info[12].decode()] = b
    constraints = []
    if cfg.sim.structure == "segments":
        big_l = cfg.robot.joint_offset_m
        for i in range(1, n):
            mount = f"mount_{i + 1}"
            cid = p.createConstraint(bodies[i - 1], link_index[mount], bodies[i], -1, p.JOINT_FIXED,
                                     (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (big_l, 0.0, 0.0),
                                     physicsClientId=client)
            p.changeConstraint(cid, maxForce=CONSTRAINT_MAX_FORCE_N, physicsClientId=client)
            constraints.append(cid)
    legs = [LegJoints(i, s, tuple(joint_index[f"{leg_name(i, s)}_m{k}"] for k in (1, 2, 3)),
                      link_index[f"{leg_name(i, s)}_tip"], body_of[f"{leg_name(i, s)}_tip"])
            for i, s in leg_order(n)]
    pitch = [joint_index[f"pitch_{i}"] for i in range(2, n + 1)]
    yaw = [joint_index[f"yaw_{i}"] for i in range(2, n + 1)]
    return RobotIndex(body=bodies[0], segments=n, joint_index=joint_index, link_index=link_index,
                      legs=legs, trunks=[link_index[f"trunk_{i}"] for i in range(1, n + 1)],
                      pitch=pitch, yaw=yaw,
                      motor_joints=[j for leg in legs for j in leg.motors],
                      passive_joints=[j for pair in zip(pitch, yaw) for j in pair],
                      tip_links=frozenset(leg.tip for leg in legs),
                      structure=cfg.sim.structure, bodies=tuple(bodies), body_of=body_of,
                      trunk_bodies=[body_of[f"trunk_{i}"] for i in range(1, n + 1)],
                      constraints=constraints, joint_offset_m=cfg.robot.joint_offset_m)


def align_segments(client, robot: RobotIndex) -> None:
    """``segments`` structure: put every trunk i >= 2 where its fore body's ``mount_i`` says
    (the fixed constraint exactly satisfied), keeping its velocity; for a caller that set
    joint angles or a base pose with resetJointState / resetBasePositionAndOrientation.
    Nothing to do for the ``chain``."""
    import pybullet as p  # only here: see load_robot
    if robot.structure != "segments":
        return
    for i in range(2, robot.segments + 1):
        fore, body = robot.trunk_bodies[i - 2], robot.trunk_bodies[i - 1]
        state = p.getLinkState(fore, robot.link_index[f"mount_{i}"], computeForwardKinematics=1,
                               physicsClientId=client)
        pos, orn = state[4], state[5]                  # the mount's link frame = trunk i's joint frame
        rot = p.getMatrixFromQuaternion(orn)
        big_l = robot.joint_offset_m
        centre = [pos[k] - rot[3 * k] * big_l for k in range(3)]   # trunk i's centre is L behind
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        p.resetBasePositionAndOrientation(body, centre, orn, physicsClientId=client)
        p.resetBaseVelocity(body, lin, ang, physicsClientId=client)


if __name__ == "__main__":   # dump the URDF of the shipped configuration
    from fcp_gait_ros.core.config import load_config
    print(build_urdf(load_config()), end="")
