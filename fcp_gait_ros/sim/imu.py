"""The head trunk's IMU, read from the simulation (``/fcp/head/imu``, sensor_msgs/Imu).

The IMU sits at the centre of the head trunk (``trunk_1``, the robot's base link), with the
axes of the trunk frame B_1 (x forward, y left, z up; docs/frames.md).  A reading is

* ``orientation``: the head trunk's orientation in ``odom`` (x, y, z, w), PyBullet's base
  orientation -- the same quaternion as ``LegState.trunk_orientation`` of the first legs;
* ``angular_velocity``: the head trunk's angular velocity [rad/s], in B_1;
* ``linear_acceleration``: the specific force [m/s^2] in B_1, as an accelerometer measures
  it: R^T (a - g) with g = (0, 0, -gravity), so +9.81 on z at rest.  a is the mean
  acceleration of the head trunk's centre since the previous reading (the difference of
  PyBullet's base velocities over the sim time between them); the first reading has none
  and takes a = 0 (the robot starts at rest).

The values are the simulator's, noise-free; the covariances (:data:`ORIENTATION_VARIANCE`
etc.) are nominal diagonals saying "known and negligible" -- not zero, which
sensor_msgs/Imu reads as "unknown".  The acceleration, a mean over the reading interval,
is the least exact of the three: the reading period (``sim.imu_publish_period_ticks``)
sets its bandwidth.

Reading only queries PyBullet: a run with an IMU keeps its trajectory bit for bit.  The
steering of the first legs may use the head's attitude from here later (no rclpy here).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from fcp_gait_ros.core.linalg import matvec_t
from fcp_gait_ros.core.pose import quat_to_matrix

__all__ = ["ImuReading", "HeadImu", "IMU_FRAME", "ORIENTATION_VARIANCE", "ANGULAR_VELOCITY_VARIANCE",
           "LINEAR_ACCELERATION_VARIANCE", "covariance"]

#: The frame of the readings: the head trunk's link frame (= its centre, axes of B_1).
IMU_FRAME = "trunk_1"
#: Diagonal variances of the readings: simulator values, noise-free (see the module docstring).
ORIENTATION_VARIANCE = 1e-12            # rad^2
ANGULAR_VELOCITY_VARIANCE = 1e-12       # (rad/s)^2
LINEAR_ACCELERATION_VARIANCE = 1e-6     # (m/s^2)^2: a mean over the reading interval


def covariance(variance: float) -> tuple[float, ...]:
    """A row-major 3 x 3 diagonal covariance (sensor_msgs/Imu's float64[9])."""
    return (variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance)


@dataclass(frozen=True)
class ImuReading:
    time_s: float
    orientation: np.ndarray             # (4,) x, y, z, w in odom
    angular_velocity: np.ndarray        # (3,) rad/s in B_1
    linear_acceleration: np.ndarray     # (3,) m/s^2 in B_1 (specific force)


class HeadImu:
    """Readings of the head trunk's IMU from a :class:`fcp_gait_ros.sim.physics.Simulation`."""

    def __init__(self, sim):
        self.sim = sim
        self.gravity = np.array([0.0, 0.0, -sim.cfg.sim.gravity_mps2])
        self._last: tuple[float, np.ndarray] | None = None    # (time, world velocity)

    def read(self) -> ImuReading:
        sim = self.sim
        body, client = sim.robot.body, sim.client
        _, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        t = sim.time_s
        v = np.array(lin, dtype=float)
        accel = np.zeros(3)
        if self._last is not None and t > self._last[0]:
            accel = (v - self._last[1]) / (t - self._last[0])
        self._last = (t, v)
        r = quat_to_matrix(orn)
        return ImuReading(time_s=t, orientation=np.array(orn, dtype=float),
                          angular_velocity=matvec_t(r, np.array(ang, dtype=float)),
                          linear_acceleration=matvec_t(r, accel - self.gravity))
