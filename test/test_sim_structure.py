"""The two structures of the simulated robot (sim.structure): one multibody (``chain``) or
one per segment joined by fixed constraints (``segments``).  The same robot either way
(names, masses, kinematics), any N for ``segments``, and the physical sanity checks each
structure must pass: standing holds its height, the tips do not sink further than the
compliant contact says, a free fall keeps its energy, the constraints hold while walking.
"""
from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from fcp_gait_ros.core import kinematics
from fcp_gait_ros.core.config import ConfigError, load_config
from fcp_gait_ros.core.scenario import load_scenario
from fcp_gait_ros.sim import model
from fcp_gait_ros.sim.physics import Simulation
from fcp_gait_ros.sim.run import run_scenario

STRUCTURES = model.STRUCTURES


def _cfg(structure: str, **over):
    return load_config(overrides={"sim.structure": structure, **over})


def _masses(sim) -> dict[str, float]:
    out = {}
    for b in sim.robot.bodies:
        out[pb.getBodyInfo(b, physicsClientId=sim.client)[0].decode()] = \
            pb.getDynamicsInfo(b, -1, physicsClientId=sim.client)[0]
        for j in range(pb.getNumJoints(b, physicsClientId=sim.client)):
            name = pb.getJointInfo(b, j, physicsClientId=sim.client)[12].decode()
            out[name] = pb.getDynamicsInfo(b, j, physicsClientId=sim.client)[0]
    return out


def test_segments_is_the_chains_robot():
    """Same joints (names, axes, limits), same links and Table I masses, same total mass;
    the chain's intersegment link mass is split between interseg_i and mount_i."""
    chain, seg = Simulation(_cfg("chain", **{"robot.segments": 4})), Simulation(_cfg("segments", **{"robot.segments": 4}))
    try:
        assert len(chain.robot.bodies) == 1 and len(seg.robot.bodies) == 4 and len(seg.robot.constraints) == 3
        assert chain.robot.joint_names == seg.robot.joint_names
        for name in chain.robot.joint_names:
            a = pb.getJointInfo(chain.robot.body, chain.robot.joint_index[name], physicsClientId=chain.client)
            b = pb.getJointInfo(seg.robot.body_of[name], seg.robot.joint_index[name], physicsClientId=seg.client)
            assert (a[2], a[8], a[9], a[13]) == (b[2], b[8], b[9], b[13]), name     # type, limits, axis
        mc, ms = _masses(chain), _masses(seg)
        assert set(ms) - set(mc) == {"mount_2", "mount_3", "mount_4"}
        for name, m in mc.items():
            if name.startswith("interseg"):
                assert ms[name] + ms["mount" + name[len("interseg"):]] == pytest.approx(m)
            else:
                assert ms[name] == pytest.approx(m), name
        assert sum(ms.values()) == pytest.approx(sum(mc.values())) == pytest.approx(model.total_mass(seg.cfg))
        # the same initial state: trunk poses, tips, leg states
        assert np.allclose(chain.trunk_poses(), seg.trunk_poses(), atol=1e-12)
        assert np.allclose(chain.tip_world_positions(), seg.tip_world_positions(), atol=1e-12)
        for a, b in zip(chain.leg_states(), seg.leg_states()):
            assert np.allclose(a.tip_position, b.tip_position, atol=1e-12)
            assert np.allclose(a.joint_angles, b.joint_angles)
    finally:
        chain.close()
        seg.close()


def test_segments_takes_any_n_and_the_chain_refuses_more_than_12():
    with pytest.raises(ConfigError, match=r"robot\.segments.*sim\.structure 'segments' takes any N"):
        Simulation(_cfg("chain", **{"robot.segments": 13}))
    for n in (20, 40):
        with Simulation(_cfg("segments", **{"robot.segments": n})) as sim:
            poses = sim.trunk_poses()
            assert poses.shape == (n, 7)
            assert np.allclose(np.diff(poses[:, 0]), -2 * sim.cfg.robot.joint_offset_m)
            assert len(sim.leg_states()) == 2 * n
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
            assert sim.is_finite()


def _random_pose(sim, rng):
    c, robot = sim.client, sim.robot
    lo, hi = np.array(sim.cfg.robot.joint_lower_rad), np.array(sim.cfg.robot.joint_upper_rad)
    for leg in robot.legs:
        for j, q in zip(leg.motors, rng.uniform(lo, hi)):
            pb.resetJointState(leg.body, j, float(q), 0.0, physicsClientId=c)
    lim = sim.cfg.robot.intersegment
    for i in range(2, robot.segments + 1):
        for kind, limit in (("pitch", lim.pitch_limit_rad), ("yaw", lim.yaw_limit_rad)):
            name = f"{kind}_{i}"
            pb.resetJointState(robot.body_of[name], robot.joint_index[name], float(rng.uniform(-limit, limit)), 0.0,
                               physicsClientId=c)
    quat = rng.normal(size=4)
    pb.resetBasePositionAndOrientation(robot.body, rng.uniform(-1, 1, 3).tolist(), (quat / np.linalg.norm(quat)).tolist(),
                                       physicsClientId=c)
    model.align_segments(c, robot)


def test_segments_states_equal_the_chains_in_any_pose():
    """Random joint angles and base pose, set alike in both: every trunk pose, tip and
    LegState field agrees (the trunks of the segments placed at their mounts), and the
    reported tips equal forward kinematics."""
    chain, seg = Simulation(_cfg("chain", **{"robot.segments": 4})), Simulation(_cfg("segments", **{"robot.segments": 4}))
    geom = kinematics.LegGeometry.from_robot(chain.cfg.robot)
    try:
        for k in range(10):
            _random_pose(chain, np.random.default_rng(k))
            _random_pose(seg, np.random.default_rng(k))
            assert np.allclose(chain.trunk_poses()[:, :3], seg.trunk_poses()[:, :3], atol=1e-9)
            assert np.allclose(np.abs(np.sum(chain.trunk_poses()[:, 3:] * seg.trunk_poses()[:, 3:], axis=1)), 1.0)
            assert np.allclose(chain.tip_world_positions(), seg.tip_world_positions(), atol=1e-9)
            for a, b in zip(chain.leg_states(), seg.leg_states()):
                assert np.allclose(b.tip_position, kinematics.forward(geom, b.joint_angles, b.side), atol=1e-6)
                assert np.allclose(a.tip_position, b.tip_position, atol=1e-9)
                assert a.intersegment_yaw == b.intersegment_yaw and a.intersegment_pitch == b.intersegment_pitch
    finally:
        chain.close()
        seg.close()


@pytest.mark.parametrize("structure", STRUCTURES)
def test_standing_still_holds_height_and_the_tips_sink_as_the_contact_says(structure):
    """2 s of the standing commands: the trunks keep their height to 2 mm and stay put,
    every tip carries its share of the weight, and a tip sinks into the ground no deeper
    than its compliant contact's load / stiffness (+ 1 mm)."""
    cfg = _cfg(structure)
    with Simulation(cfg) as sim:
        settle = None
        for k in range(200):
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
            if k == 49:
                settle = sim.trunk_poses().copy()
        end = sim.trunk_poses()
        assert np.max(np.abs(end[:, 2] - settle[:, 2])) < 0.002
        assert np.max(np.linalg.norm(end[:, :2] - settle[:, :2], axis=1)) < 0.002
        forces = sim.tip_normal_forces()
        weight = sim.total_mass_kg * cfg.sim.gravity_mps2
        assert forces.sum() == pytest.approx(weight, rel=0.02)
        assert forces.min() > 0.5 * weight / len(forces)
        mat = cfg.robot.materials
        depth = cfg.robot.tip.radius_m - sim.tip_world_positions()[:, 2]
        assert depth.max() < forces.max() / mat.tip_contact_stiffness_n_per_m + 0.001


def _energies(sim) -> tuple[float, float]:
    """(kinetic, potential) energy of every link of the robot [J]."""
    c, g = sim.client, sim.cfg.sim.gravity_mps2
    kinetic = potential = 0.0
    for b in sim.robot.bodies:
        mass, _, inertia = pb.getDynamicsInfo(b, -1, physicsClientId=c)[:3]
        pos, orn = pb.getBasePositionAndOrientation(b, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(b, physicsClientId=c)
        parts = [(mass, inertia, pos, orn, lin, ang)]
        for j in range(pb.getNumJoints(b, physicsClientId=c)):
            m, _, i_local = pb.getDynamicsInfo(b, j, physicsClientId=c)[:3]
            s = pb.getLinkState(b, j, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c)
            parts.append((m, i_local, s[0], s[1], s[6], s[7]))
        for m, i_local, p_, q_, v_, w_ in parts:
            r = np.array(pb.getMatrixFromQuaternion(q_)).reshape(3, 3)
            w_body = r.T @ np.array(w_)
            kinetic += 0.5 * m * float(np.dot(v_, v_)) + 0.5 * float(np.dot(np.array(i_local) * w_body, w_body))
            potential += m * g * p_[2]
    return kinetic, potential


@pytest.mark.parametrize("structure", STRUCTURES)
def test_a_free_fall_keeps_its_energy(structure):
    """The robot high above the ground, every joint moving, no torques: 0.3 s of free fall
    change its mechanical energy by less than 1 % of the potential energy it turned into
    kinetic (the integrator's drift; the fixed constraints of ``segments`` neither inject
    nor take energy beyond that)."""
    cfg = _cfg(structure, **{"robot.segments": 5})
    with Simulation(cfg) as sim:
        c, robot = sim.client, sim.robot
        pb.resetBasePositionAndOrientation(robot.body, [0.0, 0.0, 5.0], [0.0, 0.0, 0.0, 1.0], physicsClientId=c)
        model.align_segments(c, robot)
        rng = np.random.default_rng(3)
        for (b, j) in robot.joints():
            q = pb.getJointState(b, j, physicsClientId=c)[0]
            pb.resetJointState(b, j, q, float(rng.uniform(-2.0, 2.0)), physicsClientId=c)
        for b in robot.bodies:
            pb.resetBaseVelocity(b, [0.3, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=c)
        # the rear bodies follow their mounts' velocities after one step of the constraints
        joints = robot.joints()
        zero = {b: [j for bb, j in joints if bb == b] for b in robot.bodies}
        for _ in range(5):
            for b, js in zero.items():
                pb.setJointMotorControlArray(b, js, pb.TORQUE_CONTROL, forces=[0.0] * len(js), physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
        k0, u0 = _energies(sim)
        for _ in range(300):
            for b, js in zero.items():
                pb.setJointMotorControlArray(b, js, pb.TORQUE_CONTROL, forces=[0.0] * len(js), physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
        k1, u1 = _energies(sim)
        assert sim.tip_normal_forces().sum() == 0.0               # still in the air
        assert u0 - u1 > 0.2 * k0                                 # it fell
        assert abs((k1 + u1) - (k0 + u0)) < 0.01 * (u0 - u1), (k0, u0, k1, u1)


def test_the_fixed_constraints_hold_while_walking():
    """segments, 4 s of the flat walk: each trunk stays within 0.5 mm / 1 mrad of where its
    fore body's mount puts it."""
    cfg = _cfg("segments")
    worst = {"gap": 0.0, "angle": 0.0}

    def check(run, loop):
        sim = run.sim
        robot, c, big_l = sim.robot, sim.client, cfg.robot.joint_offset_m

        def observe(tick, states, commands):
            if tick % 10:
                return
            poses = sim.trunk_poses()
            for i in range(2, robot.segments + 1):
                s = pb.getLinkState(robot.trunk_bodies[i - 2], robot.link_index[f"mount_{i}"],
                                    computeForwardKinematics=1, physicsClientId=c)
                r_m = np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
                r_t = np.array(pb.getMatrixFromQuaternion(poses[i - 1, 3:])).reshape(3, 3)
                joint = poses[i - 1, :3] + r_t @ np.array([big_l, 0.0, 0.0])
                worst["gap"] = max(worst["gap"], float(np.linalg.norm(joint - np.array(s[4]))))
                cos = np.clip((np.trace(r_m.T @ r_t) - 1.0) / 2.0, -1.0, 1.0)
                worst["angle"] = max(worst["angle"], float(np.arccos(cos)))
        loop.observers.append(observe)
    result = run_scenario(cfg, load_scenario("flat"), ticks=400, hooks=[check], keep_history=False)
    assert not result.summary["fallen"]
    assert worst["gap"] < 0.0005 and worst["angle"] < 0.001, worst
