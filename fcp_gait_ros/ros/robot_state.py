"""The simulator's robot-state topics: the robot as ROS tools know it (docs/visualisation.md).

:class:`RobotStatePublisher` belongs to the simulator node (it owns the physics) and
publishes, from the state of tick k, stamped k * control_dt:

* ``/robot_description`` (std_msgs/String, transient local): the URDF the simulator loads
  (sim/model.py ``build_urdf``), once;
* ``/tf_static`` (tf2_msgs/TFMessage, transient local): the fixed joints (the tips), once;
* ``/tf`` every ``sim.tf_publish_period_ticks``: odom -> trunk_1 and every moving joint,
  link names = the URDF's (sim/robot_frames.py);
* ``/joint_states`` every ``sim.joint_state_publish_period_ticks``: positions, velocities
  and efforts of the 78 moving joints (legs m1..m3, then pitch_i, yaw_i);
* ``/fcp/head/imu`` every ``sim.imu_publish_period_ticks``: the head trunk's IMU
  (sim/imu.py, frame trunk_1).

All of them travel as ready serialized bytes (ros/robot_msgs.py); none is a lockstep
message and no leg node reads them.
"""
from __future__ import annotations

from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from fcp_gait_ros.ros.robot_msgs import ImuEncoder, JointStateEncoder, TfEncoder
from fcp_gait_ros.ros.topics import HEAD_IMU, JOINT_STATES, ROBOT_DESCRIPTION, TF, TF_STATIC, latched_qos, qos
from fcp_gait_ros.sim.imu import (
    ANGULAR_VELOCITY_VARIANCE,
    IMU_FRAME,
    LINEAR_ACCELERATION_VARIANCE,
    ORIENTATION_VARIANCE,
    HeadImu,
    covariance,
)
from fcp_gait_ros.sim.robot_frames import RobotFrames

__all__ = ["RobotStatePublisher"]


class RobotStatePublisher:
    """Publishers of the robot-state topics of one simulator node; see the module docstring."""

    def __init__(self, node, sim, cfg, stamp_dt_ns: int):
        self.sim, self.dt_ns = sim, stamp_dt_ns
        s = cfg.sim
        self.periods = (s.tf_publish_period_ticks, s.joint_state_publish_period_ticks, s.imu_publish_period_ticks)
        self.frames = RobotFrames(sim)
        self.imu = HeadImu(sim)
        q, latched = qos(), latched_qos()
        self.pub_tf = node.create_publisher(TFMessage, TF, q)
        self.pub_tf_static = node.create_publisher(TFMessage, TF_STATIC, latched)
        self.pub_description = node.create_publisher(String, ROBOT_DESCRIPTION, latched)
        self.pub_joint_states = node.create_publisher(JointState, JOINT_STATES, q)
        self.pub_imu = node.create_publisher(Imu, HEAD_IMU, q)
        self._tf = TfEncoder(self.frames.frames)
        self._joints = JointStateEncoder(self.frames.joint_names)
        self._imu = ImuEncoder(IMU_FRAME, covariance(ORIENTATION_VARIANCE), covariance(ANGULAR_VELOCITY_VARIANCE),
                               covariance(LINEAR_ACCELERATION_VARIANCE))
        description = String()
        description.data = self.frames.urdf
        self.pub_description.publish(description)
        self.pub_tf_static.publish(TfEncoder(self.frames.static_frames).encode(0, self.frames.static_transforms()))

    def on_tick(self, k: int) -> None:
        """Publish what is due at tick k, from the current (tick k) state."""
        tf_period, joint_period, imu_period = self.periods
        stamp_ns = k * self.dt_ns
        if k % tf_period == 0:
            self.pub_tf.publish(self._tf.encode(stamp_ns, self.frames.transforms()))
        if k % joint_period == 0:
            self.pub_joint_states.publish(self._joints.encode(stamp_ns, *self.frames.joint_states()))
        if k % imu_period == 0:
            r = self.imu.read()
            self.pub_imu.publish(self._imu.encode(stamp_ns, r.orientation, r.angular_velocity,
                                                  r.linear_acceleration))
