"""The simulated robot equals Table I, and its joints match kinematics.py and frames.py."""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb  # a hard dependency: a broken install fails here instead of skipping
import pytest

from fcp_gait_ros.core import kinematics  # noqa: E402
from fcp_gait_ros.core.config import ConfigError, load_config  # noqa: E402
from fcp_gait_ros.core.frames import Side, fore_to_leg, intersegment_rotation_trunk  # noqa: E402
from fcp_gait_ros.core.pose import quat_to_matrix  # noqa: E402
from fcp_gait_ros.sim import model  # noqa: E402
from fcp_gait_ros.sim.physics import Simulation  # noqa: E402


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module")
def sim4(cfg):
    s = Simulation(load_config(overrides={"robot.segments": 4}))
    yield s
    s.close()


def _dyn(sim, name):
    link = sim.robot.link_index[name]
    mass, _, inertia = pb.getDynamicsInfo(sim.robot.body, link, physicsClientId=sim.client)[:3]
    shapes = pb.getCollisionShapeData(sim.robot.body, link, physicsClientId=sim.client)
    return mass, np.array(inertia), shapes


def test_masses_dimensions_and_inertias_equal_table_1(cfg, sim4):
    r = cfg.robot
    assert (r.trunk.width_m, r.trunk.depth_m, r.trunk.height_m, r.trunk.mass_kg) == (0.40, 0.20, 0.05, 3.0)
    for i in range(1, 5):
        mass, inertia, shapes = _dyn(sim4, f"trunk_{i}")
        assert mass == pytest.approx(3.0)
        assert shapes[0][2] == pb.GEOM_BOX
        # x longitudinal 0.20, y lateral 0.40, z 0.05
        assert np.allclose(shapes[0][3], (0.20, 0.40, 0.05))
        assert np.allclose(inertia, model.box_inertia(3.0, 0.20, 0.40, 0.05))
        for side in "LR":
            leg = f"leg_{side}{i}"
            for k, (length, width, m) in enumerate([(0.2, 0.04, 0.9), (0.2, 0.04, 0.9), (0.3, 0.02, 0.35)], 1):
                mass, inertia, shapes = _dyn(sim4, f"{leg}_link{k}")
                assert mass == pytest.approx(m)
                assert shapes[0][2] == pb.GEOM_BOX
                assert np.allclose(shapes[0][3], (width, length, width))
                assert np.allclose(inertia, model.box_inertia(m, width, length, width))
            mass, inertia, shapes = _dyn(sim4, f"{leg}_tip")
            assert mass == pytest.approx(0.017)
            assert shapes[0][2] == pb.GEOM_SPHERE and shapes[0][3][0] == pytest.approx(0.02)
            assert np.allclose(inertia, model.sphere_inertia(0.017, 0.02))
    for i in range(2, 5):
        mass, inertia, shapes = _dyn(sim4, f"interseg_{i}")
        assert mass == pytest.approx(model.INTERSEGMENT_LINK_MASS_KG)
        assert np.allclose(inertia, model.INTERSEGMENT_LINK_INERTIA_KGM2)
        assert shapes == ()
    total = sum(pb.getDynamicsInfo(sim4.robot.body, link, physicsClientId=sim4.client)[0]
                for link in range(-1, pb.getNumJoints(sim4.robot.body, physicsClientId=sim4.client)))
    assert total == pytest.approx(model.total_mass(sim4.cfg))
    assert total == pytest.approx(4 * (3.0 + 2 * (0.9 + 0.9 + 0.35 + 0.017)) + 3 * 0.05)


def test_names_and_joint_types(sim4):
    idx = sim4.robot.joint_index
    info = {name: pb.getJointInfo(sim4.robot.body, j, physicsClientId=sim4.client) for name, j in idx.items()}
    for i in range(1, 5):
        for side in "LR":
            for k in (1, 2, 3):
                name = f"leg_{side}{i}_m{k}"
                assert info[name][2] == pb.JOINT_REVOLUTE
                assert info[name][12].decode() == f"leg_{side}{i}_link{k}"
            assert info[f"leg_{side}{i}_tip_joint"][2] == pb.JOINT_FIXED
    for i in range(2, 5):
        assert info[f"pitch_{i}"][2] == pb.JOINT_REVOLUTE and info[f"yaw_{i}"][2] == pb.JOINT_REVOLUTE
        # chain from the head: trunk_{i-1} -> pitch_i -> interseg_i -> yaw_i -> trunk_i
        assert info[f"yaw_{i}"][12].decode() == f"trunk_{i}"
        assert info[f"pitch_{i}"][12].decode() == f"interseg_{i}"
        parent = info[f"pitch_{i}"][16]
        assert sim4.robot.link_index[f"trunk_{i - 1}"] == parent
    assert pb.getBodyInfo(sim4.robot.body, physicsClientId=sim4.client)[0].decode() == "trunk_1"


def test_urdf_for_any_n(cfg):
    for n in (3, 7):
        text = model.build_urdf(load_config(overrides={"robot.segments": n}))
        assert text.count("<link name=\"trunk_") == n
        assert text.count("_tip\">") == 2 * n
        assert text.count("name=\"pitch_") == n - 1


def test_link_count_and_the_pybullet_link_limit():
    # 10 N - 2 links; N = 12 is the largest robot PyBullet's body queries hold (measured:
    # N = 13, 128 links, fails in getBasePositionAndOrientation)
    c = pb.connect(pb.DIRECT)
    try:
        for n in (3, model.MAX_SEGMENTS):
            robot = model.load_robot(c, load_config(overrides={"robot.segments": n}), (0.0, 0.0, 0.3))
            assert pb.getNumJoints(robot.body, physicsClientId=c) == model.link_count(n)
            pb.getBasePositionAndOrientation(robot.body, physicsClientId=c)
            pb.removeBody(robot.body, physicsClientId=c)
        assert model.MAX_SEGMENTS == 12
        with pytest.raises(ConfigError, match=r"robot\.segments: 13 segments are 128 links"):
            model.load_robot(c, load_config(overrides={"robot.segments": 13}), (0.0, 0.0, 0.3))
    finally:
        pb.disconnect(c)


def test_launcher_refuses_too_many_segments_before_starting(tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "fcp_gait_ros.launch.cli", "--layout", "direct",
                          "--param", "robot.segments:=13", "--duration", "0.1", "--quiet",
                          "--run-dir", str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "robot.segments" in out.stderr and "N <= 12" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "run").exists()


def _set_random_pose(sim, rng):
    body, c = sim.robot.body, sim.client
    lo, hi = np.array(sim.cfg.robot.joint_lower_rad), np.array(sim.cfg.robot.joint_upper_rad)
    for leg in sim.robot.legs:
        for j, q in zip(leg.motors, rng.uniform(lo, hi)):
            pb.resetJointState(body, j, float(q), 0.0, physicsClientId=c)
    lim = sim.cfg.robot.intersegment
    for j in sim.robot.pitch:
        pb.resetJointState(body, j, float(rng.uniform(-lim.pitch_limit_rad, lim.pitch_limit_rad)), 0.0, physicsClientId=c)
    for j in sim.robot.yaw:
        pb.resetJointState(body, j, float(rng.uniform(-lim.yaw_limit_rad, lim.yaw_limit_rad)), 0.0, physicsClientId=c)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    pb.resetBasePositionAndOrientation(body, rng.uniform(-1, 1, 3).tolist(), quat.tolist(), physicsClientId=c)


def test_reported_tip_equals_forward_kinematics(sim4):
    rng = np.random.default_rng(7)
    geom = kinematics.LegGeometry.from_robot(sim4.cfg.robot)
    worst = 0.0
    for _ in range(25):
        _set_random_pose(sim4, rng)
        for st in sim4.leg_states():
            expected = kinematics.forward(geom, st.joint_angles, st.side)
            worst = max(worst, float(np.max(np.abs(st.tip_position - expected))))
    assert worst < 1e-6
    sim4.reset()


def test_joint_sign_conventions(sim4):
    """theta_1 > 0 swings the leg forward, theta_2 > 0 lifts the femur (both sides)."""
    body, c = sim4.robot.body, sim4.client
    for leg in sim4.robot.legs[:2]:
        for j in leg.motors:
            pb.resetJointState(body, j, 0.0, 0.0, physicsClientId=c)
    base = sim4.tip_world_positions()[:2].copy()
    for leg in sim4.robot.legs[:2]:
        pb.resetJointState(body, leg.motors[0], 0.3, 0.0, physicsClientId=c)
    fwd = sim4.tip_world_positions()[:2]
    assert np.all(fwd[:, 0] > base[:, 0] + 0.1)          # forward = +x of the world (heading)
    for leg in sim4.robot.legs[:2]:
        pb.resetJointState(body, leg.motors[0], 0.0, 0.0, physicsClientId=c)
        pb.resetJointState(body, leg.motors[1], 0.3, 0.0, physicsClientId=c)
    up = sim4.tip_world_positions()[:2]
    assert np.all(up[:, 2] > base[:, 2] + 0.1)
    sim4.reset()


@pytest.mark.parametrize("yaw,pitch", [(0.3, 0.0), (0.0, 0.3), (-0.25, 0.2), (0.4, -0.35)])
def test_intersegment_angles_match_frames(sim4, yaw, pitch):
    """phi/psi reported in LegState transform fore-leg points like the actual link poses."""
    body, c = sim4.robot.body, sim4.client
    w, big_l = sim4.cfg.robot.half_width_m, sim4.cfg.robot.joint_offset_m
    seg = 3
    pb.resetJointState(body, sim4.robot.joint_index[f"yaw_{seg}"], yaw, 0.0, physicsClientId=c)
    pb.resetJointState(body, sim4.robot.joint_index[f"pitch_{seg}"], pitch, 0.0, physicsClientId=c)
    states = {(s.segment, s.side): s for s in sim4.leg_states()}
    frames = dict(zip([(s.segment, s.side) for s in sim4.leg_states()], sim4.leg_frames()))
    poses = sim4.trunk_poses()
    for side in Side:
        st = states[(seg, side)]
        assert st.intersegment_yaw == pytest.approx(yaw, abs=1e-9)
        assert st.intersegment_pitch == pytest.approx(pitch, abs=1e-9)
        assert states[(1, side)].intersegment_yaw == 0.0 and states[(1, side)].intersegment_pitch == 0.0
        o_f, r_f = frames[(seg - 1, side)]
        o_i, r_i = frames[(seg, side)]
        for point in ([0.1, 0.4, 0.2], [-0.2, 0.3, -0.1], [0.0, 0.0, 0.0]):
            world = o_f + r_f @ np.array(point)
            actual = r_i.T @ (world - o_i)
            predicted = fore_to_leg(point, st.intersegment_yaw, st.intersegment_pitch, side, w, big_l)
            assert np.allclose(actual, predicted, atol=1e-6)
    # R_{i<-i-1} of frames.py from the trunk poses themselves
    r_fore, r_rear = quat_to_matrix(poses[seg - 2, 3:]), quat_to_matrix(poses[seg - 1, 3:])
    assert np.allclose(r_rear.T @ r_fore, intersegment_rotation_trunk(yaw, pitch), atol=1e-6)
    if yaw > 0:   # phi > 0: the fore trunk turned to the right of trunk i (seen from above)
        assert (r_rear.T @ r_fore)[1, 0] < 0
    if pitch > 0:  # psi > 0: the fore trunk nose-down relative to trunk i
        assert (r_rear.T @ r_fore)[2, 0] < 0
    sim4.reset()


def test_trunk_centres_and_spacing(sim4):
    poses = sim4.trunk_poses()
    big_l = sim4.cfg.robot.joint_offset_m
    for i in range(4):
        assert poses[i, 0] == pytest.approx(-2 * big_l * i, abs=1e-9)
        assert poses[i, 1] == pytest.approx(0.0, abs=1e-9)
    h = sim4.cfg.gait.control_area.lz_m / 2 + sim4.cfg.robot.tip.radius_m
    assert np.allclose(poses[:, 2], h)
    tips = sim4.tip_world_positions()
    assert np.allclose(tips[:, 2], sim4.cfg.robot.tip.radius_m, atol=1e-9)    # resting on z = 0
    assert np.allclose(np.abs(tips[:, 1]), sim4.cfg.robot.half_width_m + sim4.cfg.gait.target_y_m)
    assert math.isclose(sim4.time_s, 0.0)
