"""The physical world: PyBullet stepping of the centipede on a scenario's terrain.

:class:`Simulation` owns one PyBullet client (DIRECT unless a GUI is asked for and a
display exists).  Each control tick the caller

1. reads :meth:`Simulation.leg_states` (one :class:`~fcp_gait_ros.core.messages.LegState` per
   leg, in the order L1, R1, L2, R2, ..., LN, RN),
2. hands the legs' answers to :meth:`Simulation.apply_commands` (the latest desired
   angles of every leg are kept; a leg without a new command keeps its old one),
3. calls :meth:`Simulation.step_tick`: ``cfg.sim.physics_steps_per_tick`` physics steps
   of ``cfg.sim.physics_dt_s``, each applying the PD torque of eq. (1)
   (modes.pd_torque, saturated at robot.motor_torque_limit_nm) toward the latest desired
   angles and the intersegment spring-damper torques, as explicit joint torques.

Every call sequence is deterministic: the same calls give bit-identical states
(docs/simulation.md).  No rclpy here.
"""
from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np
import pybullet as p

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.allocation import probe_points
from fcp_gait_ros.core.frames import Side, leg_axes, leg_origin
from fcp_gait_ros.core.linalg import matmul, matvec, matvec_t
from fcp_gait_ros.core.messages import LegCommand, LegState
from fcp_gait_ros.core.pose import quat_to_matrix
from fcp_gait_ros.core.scenario import FlatTerrain, Scenario
from fcp_gait_ros.sim.falls import upside_down
from fcp_gait_ros.sim.model import RobotIndex, leg_order, load_robot, total_mass
from fcp_gait_ros.sim.terrain import build_terrain, start_height

__all__ = ["Simulation", "InitialStart", "initial_start", "explicit_damping_margin", "ROBOT_GROUP", "TERRAIN_GROUP",
           "PROBE_RANGE_M"]

#: Collision filter groups: robot links collide with the terrain only (no self-collision,
#: and the probe rays see only the terrain).
ROBOT_GROUP, TERRAIN_GROUP = 0x2, 0x1
#: The height probe of the first legs casts a ray along the leg's z from -R to +R [m].
PROBE_RANGE_M = 1.0


@dataclass(frozen=True)
class InitialStart:
    """Offsets of a run's initial state from the nominal start (VI.A)."""
    dx: float = 0.0                  # [m] of the head trunk's start position
    dy: float = 0.0
    yaw: float = 0.0                 # [rad] of the robot's start heading
    joint_offsets: tuple = ()        # [rad] per motor, leg order; empty: none


def initial_start(perturbation, motors: int) -> InitialStart:
    """The perturbation of ``sim.perturbation`` (seed 0: none): uniform within
    +-position_m in x and y, +-yaw_rad of heading, +-joint_rad on every motor, drawn from
    ``numpy.random.default_rng(seed)`` -- the same numbers on every machine."""
    if perturbation.seed == 0:
        return InitialStart(joint_offsets=(0.0,) * motors)
    rng = np.random.default_rng(perturbation.seed)
    dx, dy = (float(v) for v in rng.uniform(-perturbation.position_m, perturbation.position_m, 2))
    yaw = float(rng.uniform(-perturbation.yaw_rad, perturbation.yaw_rad))
    joints = tuple(float(v) for v in rng.uniform(-perturbation.joint_rad, perturbation.joint_rad, motors))
    return InitialStart(dx, dy, yaw, joints)


def explicit_damping_margin(cfg) -> float:
    """How far the tibia is from the explicit-damping chatter of motor 3 in the standing
    posture (docs/simulation.md, "Stability").

    Measured with a knee step of a leg in the air at dt = 1 ms, K_d = 10: stable with the
    inertia of link 3 + tip about motor 3 at 0.30 kg (I = 0.0105 kg m^2), chattering at
    0.27 kg (I = 0.0096).  The boundary scales as K_d dt, so the margin is
    I / (I_boundary * K_d dt / 0.01); Table I gives 1.2 at K_d 10 (Table II's, shipped), 1.7 at 7.
    A straighter knee couples femur and tibia into a lighter mode than this one, which
    this margin does not see: the walking postures chatter at K_d 10 and need K_d <= 7
    at 1 ms (test_sim_physics.py; docs/paper-notes.md, "K_d").
    """
    r = cfg.robot
    l3 = r.link3.length_m
    inertia = r.link3.mass_kg * l3 * l3 / 3.0 + r.tip.mass_kg * l3 * l3
    boundary = 0.0100 * (cfg.gait.kd * cfg.sim.physics_dt_s) / 0.01
    return inertia / boundary


class Simulation:
    """PyBullet world of one scenario; see the module docstring for the tick protocol."""

    def __init__(self, cfg, scenario: Scenario | None = None, gui: bool = False):
        self.cfg = cfg
        self.scenario = scenario
        self.terrain = scenario.terrain if scenario is not None else FlatTerrain()
        want_gui = bool(gui)
        if want_gui and not os.environ.get("DISPLAY"):
            warnings.warn("no display (DISPLAY unset): running PyBullet headless", stacklevel=2)
            want_gui = False
        self.gui = want_gui
        self.client = p.connect(p.GUI if want_gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to PyBullet")
        self._geom = kinematics.LegGeometry.from_robot(cfg.robot)
        margin = explicit_damping_margin(cfg)
        if margin < 1.05:
            warnings.warn(f"explicit PD at physics_dt_s={cfg.sim.physics_dt_s}: tibia inertia margin {margin:.2f} "
                          "(< 1.05); motor 3 may chatter (docs/simulation.md, 'Stability')", stacklevel=2)
        self._order = leg_order(cfg.robot.segments)
        self._leg_slot = {key: k for k, key in enumerate(self._order)}
        w = cfg.robot.half_width_m
        # constant per side: the leg frame's origin and axes in the trunk frame
        self._side_origin = {side: leg_origin(side, w) for side in Side}
        self._side_axes = {side: leg_axes(side) for side in Side}
        self.reset()

    # ------------------------------------------------------------------ lifecycle

    def reset(self) -> None:
        """Rebuild the world: the initial state, bit-identical to a fresh Simulation."""
        cfg, c = self.cfg, self.client
        sim, robot = cfg.sim, cfg.robot
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -sim.gravity_mps2, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=sim.physics_dt_s, numSubSteps=0,
                                    numSolverIterations=sim.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
        self.terrain_bodies = build_terrain(c, self.terrain, robot.materials)
        for b in self.terrain_bodies:
            p.setCollisionFilterGroupMask(b, -1, TERRAIN_GROUP, TERRAIN_GROUP | ROBOT_GROUP,
                                          physicsClientId=c)
        # Initial state (VI.A): every tip at modes.initial_tip = (0, Y_tgt, L_z/2) in its leg
        # frame, the trunks in a straight line along +x, the tip spheres resting on the ground.
        # On a descending staircase's landing the whole robot starts start_height higher.
        tip0 = modes.initial_tip(cfg.gait)
        height = float(tip0[2]) + robot.tip.radius_m + start_height(self.terrain)
        start = initial_start(sim.perturbation, 6 * robot.segments)
        self.robot: RobotIndex = load_robot(c, cfg, (start.dx, start.dy, height),
                                            p.getQuaternionFromEuler((0.0, 0.0, start.yaw)))
        robot_index = self.robot
        motor_keys = [(leg.body, j) for leg in robot_index.legs for j in leg.motors]
        self.initial_angles = {side: kinematics.inverse(self._geom, tip0, side).angles for side in Side}
        desired = []
        for leg in robot_index.legs:
            for j, q in zip(leg.motors, self.initial_angles[leg.side]):
                p.resetJointState(leg.body, j, q + start.joint_offsets[len(desired)], 0.0, physicsClientId=c)
                desired.append(q)
        self._desired = np.array(desired, dtype=float)
        mat = robot.materials
        tip_keys = {(leg.body, leg.tip) for leg in robot_index.legs}
        for body in robot_index.bodies:
            n_joints = p.getNumJoints(body, physicsClientId=c)
            # Velocity motors off: the joints are driven by explicit torques only.
            p.setJointMotorControlArray(body, list(range(n_joints)), p.VELOCITY_CONTROL,
                                        forces=[0.0] * n_joints, physicsClientId=c)
            p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
            for link in range(-1, n_joints):
                tip = (body, link) in tip_keys
                p.changeDynamics(body, link,
                                 lateralFriction=mat.tip_friction if tip else mat.link_friction,
                                 restitution=mat.tip_restitution if tip else mat.link_restitution,
                                 jointDamping=0.0, physicsClientId=c)
                p.setCollisionFilterGroupMask(body, link, ROBOT_GROUP, TERRAIN_GROUP, physicsClientId=c)
                if tip and mat.tip_contact_stiffness_n_per_m > 0.0:      # compliant rubber tip
                    p.changeDynamics(body, link, contactStiffness=mat.tip_contact_stiffness_n_per_m,
                                     contactDamping=mat.tip_contact_damping_ns_per_m, physicsClientId=c)
        self._tip_keys = [(leg.body, leg.tip) for leg in robot_index.legs]
        passive_keys = [(robot_index.body_of[name], robot_index.joint_index[name])
                        for name in robot_index.joint_names[len(motor_keys):]]
        # per body: its joints in PyBullet order and where their values go in the flat
        # arrays of joint_states() (motors in leg order, then pitch_2, yaw_2, ...)
        keys = motor_keys + passive_keys
        # (read in body order: _read_order[r] is the flat index of the r-th joint read)
        self._body_joints, read_order = [], []
        for body in robot_index.bodies:
            slots = [k for k, key in enumerate(keys) if key[0] == body]
            self._body_joints.append((body, [keys[k][1] for k in slots], len(read_order), len(read_order) + len(slots)))
            read_order += slots
        self._read_order = np.array(read_order, dtype=np.intp)
        self._from_read = np.argsort(self._read_order)     # flat index -> position in the read
        self._single_body = len(robot_index.bodies) == 1
        self._motor = list(self.robot.motor_joints)
        self._passive = list(self.robot.passive_joints)
        self._joints = self._motor + self._passive
        self._nm = len(self._motor)
        inter = robot.intersegment
        n1 = robot.segments - 1
        self._k = np.array([inter.pitch_stiffness_nm_per_rad, inter.yaw_stiffness_nm_per_rad] * n1)
        self._d = np.array([inter.pitch_damping_nms_per_rad, inter.yaw_damping_nms_per_rad] * n1)
        self._tau = np.zeros(len(self._joints))
        g = cfg.gait
        self._kp, self._limit = g.kp, robot.motor_torque_limit_nm
        self._kd = np.full(self._nm, g.kd)      # per motor: a LegCommand may set its leg's (kd)
        self._steps_per_tick = sim.physics_steps_per_tick
        self._read_joints = self._pybullet_joint_states
        # the height probe's rays under allocation.probe_points (config only), both ends
        self._probe_points = {side: [(np.array([x, y, -PROBE_RANGE_M]), np.array([x, y, PROBE_RANGE_M]))
                                     for x, y in probe_points(cfg, side)] for side in Side}
        self._observed = None
        self._tip_list = [leg.tip for leg in self.robot.legs]
        self._trunk_links = [t for t in self.robot.trunks if t >= 0]
        self._name_of_link = {(self.robot.body_of[k], v): k for k, v in self.robot.link_index.items()}
        # per body: its tip links and where they go in leg order (tip_world_positions)
        self._body_tips = [(body, [leg.tip for leg in self.robot.legs if leg.body == body],
                            [k for k, leg in enumerate(self.robot.legs) if leg.body == body])
                           for body in self.robot.bodies]
        self.tick = 0
        self.physics_steps = 0
        self._tick_mean = sim.contact_sensing == "tick_mean"
        self._sensed_forces: np.ndarray | None = None    # tick_mean: the last tick's mean

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    @property
    def time_s(self) -> float:
        """Sim time [s] of the current tick."""
        return self.tick * self.cfg.sim.control_dt_s

    @property
    def total_mass_kg(self) -> float:
        return total_mass(self.cfg)

    # ------------------------------------------------------------------ commands and stepping

    def desired_angles(self) -> np.ndarray:
        """The latest desired angles, shape (2N, 3) in leg order."""
        return self._desired.reshape(-1, 3).copy()

    def apply_commands(self, commands) -> None:
        """Store the desired angles and the motor damping (kd; NaN: gait.kd) of each
        LegCommand (other legs keep theirs)."""
        for cmd in commands:
            side = cmd.side if isinstance(cmd.side, Side) else (
                Side.from_index(cmd.side) if isinstance(cmd.side, int) else Side(cmd.side))
            key = (int(cmd.segment), side)
            if key not in self._leg_slot:
                raise ValueError(f"LegCommand for unknown leg {key!r}")
            q = np.asarray(cmd.desired_joint_angles, dtype=float)
            if q.shape != (3,) or not np.all(np.isfinite(q)):
                raise ValueError(f"LegCommand of leg {key}: desired_joint_angles must be 3 finite numbers, got {q!r}")
            k = self._leg_slot[key]
            self._desired[3 * k:3 * k + 3] = q
            kd = float(cmd.kd)
            self._kd[3 * k:3 * k + 3] = self.cfg.gait.kd if math.isnan(kd) else kd

    def _pybullet_joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.client
        if self._single_body:
            states = p.getJointStates(self.robot.body, self._joints, physicsClientId=c)
            return np.array([s[0] for s in states]), np.array([s[1] for s in states])
        qs, vs = [], []
        for body, joints, _, _ in self._body_joints:
            for st in p.getJointStates(body, joints, physicsClientId=c):
                qs.append(st[0])
                vs.append(st[1])
        back = self._from_read
        return np.array(qs).take(back), np.array(vs).take(back)

    def physics_step(self) -> None:
        """One physics step: eq. (1) on every motor, springs on the intersegment joints."""
        c = self.client
        q, v = self._read_joints()
        nm = self._nm
        tau = self._tau
        modes.pd_torque(self._kp, self._kd, self._desired, q[:nm], v[:nm], self._limit, out=tau[:nm])  # eq. (1)
        tau[nm:] = -self._k * q[nm:] - self._d * v[nm:]
        if self._single_body:
            p.setJointMotorControlArray(self.robot.body, self._joints, p.TORQUE_CONTROL, forces=tau.tolist(),
                                        physicsClientId=c)
        else:
            forces = tau.take(self._read_order).tolist()
            for body, joints, a, b in self._body_joints:
                p.setJointMotorControlArray(body, joints, p.TORQUE_CONTROL, forces=forces[a:b],
                                            physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
        self.physics_steps += 1

    def applied_torques(self) -> np.ndarray:
        """Torques of the last physics step: motors (2N x 3, flat, leg order), then the
        intersegment joints (pitch_2, yaw_2, ...).  (PyBullet reports 0 in TORQUE_CONTROL.)"""
        return self._tau.copy()

    def step_tick(self) -> None:
        """Advance one control tick (cfg.sim.physics_steps_per_tick physics steps).  With
        ``sim.contact_sensing: tick_mean`` the tips' normal forces are read after every
        step and their mean is what the legs sense (:meth:`sensed_tip_forces`)."""
        step = self.physics_step
        if self._tick_mean:
            total = np.zeros(len(self._tip_keys))
            for _ in range(self._steps_per_tick):
                step()
                total += self.tip_normal_forces()
            self._sensed_forces = total / self._steps_per_tick
        else:
            for _ in range(self._steps_per_tick):
                step()
        self.tick += 1

    def sensed_tip_forces(self) -> np.ndarray:
        """The tips' normal forces as the legs' sensors read them [N], leg order: the last
        physics step's (``sim.contact_sensing: last_step``), or the mean over the last
        tick's steps (``tick_mean``; the current step's before the first tick)."""
        if self._sensed_forces is None:
            return self.tip_normal_forces()
        return self._sensed_forces.copy()

    # ------------------------------------------------------------------ state

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(angles, velocities) of every joint: motors in leg order (2N x 3), then
        pitch_2, yaw_2, pitch_3, ... (as one flat array each)."""
        return self._read_joints()

    def trunk_poses(self) -> np.ndarray:
        """Pose of every trunk centre in the world: (N, 7) rows x, y, z, qx, qy, qz, qw."""
        c, body = self.client, self.robot.body
        out = np.empty((self.cfg.robot.segments, 7))
        if not self._single_body:                  # every trunk is the base of its own body
            for i, b in enumerate(self.robot.trunk_bodies):
                pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=c)
                out[i, :3], out[i, 3:] = pos, orn
            return out
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        out[0, :3], out[0, 3:] = pos, orn
        if self._trunk_links:
            ls = p.getLinkStates(body, self._trunk_links, computeForwardKinematics=1, physicsClientId=c)
            for i, s in enumerate(ls, start=1):
                out[i, :3], out[i, 3:] = s[0], s[1]   # centre of mass frame = trunk centre
        return out

    def tip_world_positions(self) -> np.ndarray:
        """Centre of every tip sphere in the world, (2N, 3) in leg order."""
        if self._single_body:
            ls = p.getLinkStates(self.robot.body, self._tip_list, computeForwardKinematics=1,
                                 physicsClientId=self.client)
            return np.array([s[4] for s in ls])
        out = np.empty((len(self._tip_list), 3))
        for body, tips, slots in self._body_tips:
            ls = p.getLinkStates(body, tips, computeForwardKinematics=1, physicsClientId=self.client)
            out[slots] = [s[4] for s in ls]
        return out

    def _contacts(self) -> list:
        """getContactPoints of every robot body (A = the robot's link)."""
        if self._single_body:
            return p.getContactPoints(bodyA=self.robot.body, physicsClientId=self.client)
        out = []
        for body in self.robot.bodies:
            out.extend(p.getContactPoints(bodyA=body, physicsClientId=self.client))
        return out

    def tip_normal_forces(self) -> np.ndarray:
        """Sum of the terrain's normal forces on each tip [N] (last physics step), leg order."""
        forces: dict[tuple[int, int], float] = {}
        for cp in self._contacts():
            key = (cp[1], cp[3])
            forces[key] = forces.get(key, 0.0) + cp[9]
        return np.array([forces.get(t, 0.0) for t in self._tip_keys])

    def body_ground_contacts(self) -> list[str]:
        """Names of the robot links other than the tips touching the terrain (sorted)."""
        return sorted(self.body_ground_contact_points())

    def body_ground_contact_points(self) -> dict[str, list[tuple[float, float, float]]]:
        """The terrain's contact points (on the terrain, world frame) of every robot link
        other than the tips touching it, by link name."""
        tips = set(self._tip_keys)
        out: dict[str, list[tuple[float, float, float]]] = {}
        for cp in self._contacts():
            key = (cp[1], cp[3])
            if key not in tips:
                out.setdefault(self._name_of_link[key], []).append(tuple(cp[6]))
        return out

    def rolled_over(self) -> list[int]:
        """Segments whose trunk is upside down (its z axis points below the horizon)."""
        return upside_down(self.trunk_poses())

    def max_joint_speed(self) -> float:
        """Largest |joint velocity| [rad/s]; near PyBullet's 100 rad/s cap means divergence."""
        _, v = self.joint_states()
        return float(np.max(np.abs(v)))

    def is_finite(self) -> bool:
        q, v = self.joint_states()
        return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v))
                    and np.all(np.isfinite(self.trunk_poses())))

    def leg_frames(self, poses: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """(origin, R) of every leg frame C_i^s in the world, leg order: x_world = origin + R x_leg."""
        poses = self.trunk_poses() if poses is None else poses
        origins, axes = self._side_origin, self._side_axes
        rts = [quat_to_matrix(pose[3:]) for pose in poses]
        out = []
        for seg, side in self._order:
            rt = rts[seg - 1]
            out.append((poses[seg - 1, :3] + matvec(rt, origins[side]), matmul(rt, axes[side])))
        return out

    def probe_depths(self, frames=None) -> np.ndarray:
        """(2, 3): z in C_1^s (down) of the terrain under the candidate points of the two
        first legs (rows L1, R1; columns forward, left, right); NaN where no terrain is hit."""
        frames = self.leg_frames() if frames is None else frames
        starts, ends = [], []
        for k, side in enumerate((Side.LEFT, Side.RIGHT)):
            origin, rot = frames[k]
            for low, high in self._probe_points[side]:
                starts.append((origin + matvec(rot, low)).tolist())
                ends.append((origin + matvec(rot, high)).tolist())
        hits = p.rayTestBatch(starts, ends, collisionFilterMask=TERRAIN_GROUP,
                              physicsClientId=self.client)
        out = np.full(6, np.nan)
        for k, hit in enumerate(hits):
            if hit[0] >= 0:
                out[k] = -PROBE_RANGE_M + 2.0 * PROBE_RANGE_M * hit[2]
        return out.reshape(2, 3)

    def leg_states(self, tick: int | None = None) -> list[LegState]:
        """Every LegState.msg field of every leg at the current state, leg order."""
        tick = self.tick if tick is None else int(tick)
        q, v = self.joint_states()
        nm = self._nm
        qm, vm = q[:nm].reshape(-1, 3), v[:nm].reshape(-1, 3)
        qp = q[nm:].reshape(-1, 2)                  # rows: (pitch_i, yaw_i), i = 2..N
        poses = self.trunk_poses()
        frames = self.leg_frames(poses)
        tips = self.tip_world_positions()
        forces = self.sensed_tip_forces()
        probes = self.probe_depths(frames[:2])
        # what the run's metrics read at this state (SimulationRun.advance), read once
        self._observed = (self.physics_steps, self.tick, poses, tips)
        threshold = self.cfg.sim.contact_force_threshold_n
        nan3 = np.full(3, np.nan)
        # rows of fresh arrays: no copies needed (nothing else holds them)
        qm, vm = qm.copy(), vm.copy()
        positions, orientations = poses[:, :3].copy(), poses[:, 3:].copy()
        forces = forces.tolist()
        qp = qp.tolist()
        out = []
        append = out.append
        for k, (seg, side) in enumerate(self._order):
            origin, rot = frames[k]
            tip_leg = matvec_t(rot, tips[k] - origin)
            yaw, pitch = (0.0, 0.0) if seg == 1 else (qp[seg - 2][1], qp[seg - 2][0])
            f = forces[k]
            append(LegState(
                tick=tick, segment=seg, side=side,
                joint_angles=qm[k], joint_velocities=vm[k],
                tip_position=tip_leg, contact=f > threshold,
                normal_force=f,
                intersegment_yaw=yaw, intersegment_pitch=pitch,
                trunk_position=positions[seg - 1],
                trunk_orientation=orientations[seg - 1],
                probe_depths=probes[side.index].copy() if seg == 1 else nan3.copy()))
        return out

    def observed(self) -> tuple[np.ndarray, np.ndarray]:
        """(trunk_poses(), tip_world_positions()) of the current state: the arrays the
        last ``leg_states()`` read if nothing has stepped since, else read now."""
        obs = self._observed
        if obs is not None and obs[0] == self.physics_steps and obs[1] == self.tick:
            return obs[2], obs[3]
        return self.trunk_poses(), self.tip_world_positions()

    def standing_commands(self, tick: int | None = None) -> list[LegCommand]:
        """Commands holding every tip at modes.initial_tip (mode 4), for tests and benches."""
        tick = self.tick if tick is None else tick
        tip0 = modes.initial_tip(self.cfg.gait)
        return [LegCommand(tick=tick, segment=seg, side=side,
                           desired_joint_angles=np.array(self.initial_angles[side]),
                           desired_tip_position=tip0.copy(), mode=4, ik_clamped=False)
                for seg, side in self._order]

    def state_digest(self) -> bytes:
        """Bytes of the full joint and trunk state, for bit-identity checks."""
        q, v = self.joint_states()
        return np.concatenate([q, v, self.trunk_poses().ravel()]).tobytes()
