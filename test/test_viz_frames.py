"""The robot as ROS tools see it, without ROS transport: the TF tree against the URDF and
PyBullet, the joint states' names, the head IMU against the head trunk's pose, and the
CDR encoders of /tf, /joint_states and /fcp/head/imu against rclpy's own serialization."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.pose import quat_to_matrix
from fcp_gait_ros.core.scenario import load_scenario
from fcp_gait_ros.sim.imu import IMU_FRAME, HeadImu
from fcp_gait_ros.sim.model import build_urdf
from fcp_gait_ros.sim.physics import Simulation
from fcp_gait_ros.sim.robot_frames import ODOM_FRAME, RobotFrames, urdf_joints, urdf_links

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def walked():
    """A simulation after 0.3 s of walking-like motion (every joint away from zero)."""
    cfg = load_config()
    sim = Simulation(cfg, load_scenario("flat"))
    rng = np.random.default_rng(3)
    commands = sim.standing_commands()
    for _k in range(30):
        for c in commands:
            c.desired_joint_angles = np.array(sim.initial_angles[c.side]) + rng.uniform(-0.3, 0.3, 3)
        sim.apply_commands(commands)
        sim.step_tick()
    yield sim
    sim.close()


def _compose(a, b):
    """Pose a * b of (7,) rows x, y, z, qx, qy, qz, qw."""
    ra = quat_to_matrix(a[3:])
    out = np.empty(7)
    out[:3] = a[:3] + ra @ b[:3]
    x1, y1, z1, w1 = a[3:]
    x2, y2, z2, w2 = b[3:]
    out[3:] = (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
               w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)
    return out


def _world_poses(frames: RobotFrames) -> dict[str, np.ndarray]:
    """Every frame's pose in odom, composed along the TF tree (/tf and /tf_static)."""
    edges = {child: (parent, row) for (parent, child), row in
             zip(frames.frames + frames.static_frames,
                 list(frames.transforms()) + list(frames.static_transforms()))}
    poses = {ODOM_FRAME: np.array([0, 0, 0, 0, 0, 0, 1.0])}

    def pose(name):
        if name not in poses:
            parent, row = edges[name]
            poses[name] = _compose(pose(parent), row)
        return poses[name]
    for name in edges:
        pose(name)
    return poses


def test_tf_tree_is_the_urdf_tree(walked):
    frames = RobotFrames(walked)
    urdf = build_urdf(walked.cfg)
    links = urdf_links(urdf)
    parent_in_urdf = {j.child: j.parent for j in urdf_joints(urdf)}
    tf_edges = frames.frames + frames.static_frames
    children = [child for _, child in tf_edges]
    # every link has exactly one transform (the root from odom), with the URDF's parent
    assert sorted(children) == sorted(links)
    assert len(children) == len(set(children))
    for parent, child in tf_edges:
        assert parent == parent_in_urdf.get(child, ODOM_FRAME), child
    assert frames.root == "trunk_1" and (ODOM_FRAME, "trunk_1") in frames.frames
    # the fixed tip joints are static, every moving joint is on /tf
    assert {c for _, c in frames.static_frames} == {n for n in links if n.endswith("_tip")}
    assert len(frames.frames) == 1 + len(frames.joint_names)


def test_tf_matches_pybullet_link_frames(walked):
    """Composing the transforms gives every link frame where PyBullet has it: the TF is the
    robot's real configuration, not just a tree of the right names."""
    frames = RobotFrames(walked)
    poses = _world_poses(frames)
    index = walked.robot.link_index
    checked = 0
    for name, link in index.items():
        if link < 0:
            pos, orn = p.getBasePositionAndOrientation(walked.robot.body, physicsClientId=walked.client)
        else:
            s = p.getLinkState(walked.robot.body, link, computeForwardKinematics=1,
                               physicsClientId=walked.client)
            pos, orn = s[4], s[5]             # the URDF link frame (not the centre of mass)
        # PyBullet reports link frames in single precision (about 1e-7 relative)
        np.testing.assert_allclose(poses[name][:3], pos, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(quat_to_matrix(poses[name][3:]), quat_to_matrix(orn), atol=1e-6,
                                   err_msg=name)
        checked += 1
    assert checked == len(urdf_links(frames.urdf))
    # and the trunk centres / tips the gait reads
    centres = walked.trunk_poses()
    offset = walked.cfg.robot.joint_offset_m
    for i in range(walked.cfg.robot.segments):
        pose = poses[f"trunk_{i + 1}"]
        centre = pose[:3] + quat_to_matrix(pose[3:]) @ np.array([0.0 if i == 0 else -offset, 0, 0])
        np.testing.assert_allclose(centre, centres[i, :3], atol=1e-9)


def test_joint_state_names_are_the_urdf_moving_joints(walked):
    frames = RobotFrames(walked)
    moving = [j.name for j in urdf_joints(frames.urdf) if j.kind != "fixed"]
    assert sorted(frames.joint_names) == sorted(moving)
    assert len(frames.joint_names) == len(set(frames.joint_names)) == 78
    q, v, effort = frames.joint_states()
    for name, value in zip(frames.joint_names, q):
        j = walked.robot.joint_index[name]
        assert value == p.getJointState(walked.robot.body, j, physicsClientId=walked.client)[0]
    assert len(v) == len(effort) == 78 and np.any(effort != 0.0)


def test_imu_orientation_is_the_head_trunk_pose(walked):
    imu = HeadImu(walked)
    first = imu.read()
    head = walked.trunk_poses()[0]
    assert IMU_FRAME == "trunk_1"
    np.testing.assert_array_equal(first.orientation, head[3:])
    # the first reading has no previous velocity: the specific force of rest, +g up in odom
    up = quat_to_matrix(head[3:]) @ first.linear_acceleration
    np.testing.assert_allclose(up, [0, 0, walked.cfg.sim.gravity_mps2], atol=1e-9)
    # angular velocity: PyBullet's, in the trunk frame
    _, w = p.getBaseVelocity(walked.robot.body, physicsClientId=walked.client)
    np.testing.assert_allclose(quat_to_matrix(head[3:]) @ first.angular_velocity, w, atol=1e-12)


def test_imu_acceleration_is_the_velocity_change():
    cfg = load_config()
    sim = Simulation(cfg, load_scenario("flat"))
    try:
        imu = HeadImu(sim)
        imu.read()
        v0 = np.array(p.getBaseVelocity(sim.robot.body, physicsClientId=sim.client)[0])
        for _ in range(5):
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
        reading = imu.read()
        v1 = np.array(p.getBaseVelocity(sim.robot.body, physicsClientId=sim.client)[0])
        a = (v1 - v0) / (5 * cfg.sim.control_dt_s)
        r = quat_to_matrix(reading.orientation)
        np.testing.assert_allclose(r @ reading.linear_acceleration, a + [0, 0, cfg.sim.gravity_mps2], atol=1e-9)
    finally:
        sim.close()


def test_reading_frames_and_imu_leaves_the_trajectory_unchanged():
    cfg = load_config()
    digests = []
    for read in (False, True):
        sim = Simulation(cfg, load_scenario("flat"))
        frames, imu = RobotFrames(sim), HeadImu(sim)
        for _ in range(15):
            if read:
                frames.transforms()
                frames.joint_states()
                imu.read()
            sim.apply_commands(sim.standing_commands())
            sim.step_tick()
        digests.append(sim.state_digest())
        sim.close()
    assert digests[0] == digests[1]


# --------------------------------------------------------------------------- CDR encoders

def test_tf_encoder_matches_rclpy(walked):
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    from fcp_gait_ros.ros.robot_msgs import TfEncoder
    frames = RobotFrames(walked)
    rows = frames.transforms()
    rows[3, 0] = -0.0                       # bit patterns survive
    rows[4, 1] = 5e-324
    data = TfEncoder(frames.frames).encode(12_340_000_000 + 5, rows)
    msg = TFMessage()
    for (parent, child), r in zip(frames.frames, rows):
        t = TransformStamped(child_frame_id=child)
        t.header.frame_id = parent
        t.header.stamp.sec, t.header.stamp.nanosec = 12, 340_000_005
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, r[:3])
        q = t.transform.rotation
        q.x, q.y, q.z, q.w = map(float, r[3:])
        msg.transforms.append(t)
    ref = serialize_message(msg)
    assert len(data) == len(ref)
    back = deserialize_message(data, TFMessage)
    assert back == msg
    got = np.array([[t.transform.translation.x, t.transform.translation.y, t.transform.translation.z,
                     t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                     t.transform.rotation.w] for t in back.transforms])
    assert got.tobytes() == rows.tobytes()
    with pytest.raises(ValueError):
        TfEncoder(frames.frames).encode(0, rows[:-1])


def test_joint_state_encoder_matches_rclpy(walked):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from fcp_gait_ros.ros.robot_msgs import JointStateEncoder
    frames = RobotFrames(walked)
    q, v, e = frames.joint_states()
    data = JointStateEncoder(frames.joint_names).encode(1_500_000_000, q, v, e)
    msg = JointState(name=frames.joint_names, position=list(q), velocity=list(v), effort=list(e))
    msg.header.stamp.sec = 1
    msg.header.stamp.nanosec = 500_000_000
    assert len(data) == len(serialize_message(msg))
    back = deserialize_message(data, JointState)
    assert back.name == frames.joint_names and back.header == msg.header
    assert np.array(back.position).tobytes() == np.asarray(q).tobytes()
    assert np.array(back.velocity).tobytes() == np.asarray(v).tobytes()
    assert np.array(back.effort).tobytes() == np.asarray(e).tobytes()


def test_imu_encoder_matches_rclpy(walked):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    from fcp_gait_ros.ros.robot_msgs import ImuEncoder
    from fcp_gait_ros.sim.imu import (
        ANGULAR_VELOCITY_VARIANCE,
        LINEAR_ACCELERATION_VARIANCE,
        ORIENTATION_VARIANCE,
        covariance,
    )
    r = HeadImu(walked).read()
    enc = ImuEncoder(IMU_FRAME, covariance(ORIENTATION_VARIANCE), covariance(ANGULAR_VELOCITY_VARIANCE),
                     covariance(LINEAR_ACCELERATION_VARIANCE))
    data = enc.encode(250_000_000, r.orientation, r.angular_velocity, r.linear_acceleration)
    msg = Imu()
    msg.header.frame_id = IMU_FRAME
    msg.header.stamp.nanosec = 250_000_000
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = map(float, r.orientation)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = map(float, r.angular_velocity)
    a = msg.linear_acceleration
    a.x, a.y, a.z = map(float, r.linear_acceleration)
    msg.orientation_covariance = list(covariance(ORIENTATION_VARIANCE))
    msg.angular_velocity_covariance = list(covariance(ANGULAR_VELOCITY_VARIANCE))
    msg.linear_acceleration_covariance = list(covariance(LINEAR_ACCELERATION_VARIANCE))
    assert len(data) == len(serialize_message(msg))
    assert deserialize_message(data, Imu) == msg


def test_tf2_msgs_is_the_upstream_type():
    """The vendored tf2_msgs/msg/TFMessage has Jazzy's type hash: every ROS 2 tool (and a
    Jazzy node on the network) takes it for its own."""
    from tf2_msgs.msg import TFMessage

    from fcp_gait_ros.bag.schema import topic_type_hash
    assert TFMessage.__module__.startswith("tf2_msgs.msg")
    assert topic_type_hash("tf2_msgs/msg/TFMessage") == \
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_quaternions_of_the_moving_joints_are_unit(walked):
    rows = RobotFrames(walked).transforms()
    assert np.allclose(np.linalg.norm(rows[:, 3:], axis=1), 1.0, atol=1e-12)
    assert all(math.isfinite(v) for v in rows.ravel())
