"""Plain-Python twins of the interfaces in msg_defs/msg (same field names, same units).

The pure core and the ``direct`` layout exchange these objects; the ROS shells convert
them to and from ``fcp_gait_msgs`` (fcp_gait_ros/ros/cdr.py) field by field, with
float64 values unchanged, so every layout computes with the same numbers.
Frames: C_i^s for leg positions, ``odom`` for trunk poses (docs/frames.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from fcp_gait_ros.core.frames import Side

__all__ = ["Command", "AllocationMode", "LegState", "LegCommand", "ForeLegPosition",
           "Contact", "InMode4", "SteeringCommand", "NAN3"]

NAN3 = np.full(3, np.nan)


class Command(IntEnum):
    """Operator commands (SteeringCommand.COMMAND_*)."""
    STOP = 0
    FORWARD = 1
    LEFT = 2
    RIGHT = 3


class AllocationMode(IntEnum):
    """Where the first legs place their new contact point (SteeringCommand.ALLOCATION_*)."""
    FORWARD = 0
    LEFT = 1
    RIGHT = 2


@dataclass(slots=True)
class LegState:
    """Simulator -> leg, tick k (LegState.msg)."""
    tick: int
    segment: int
    side: Side
    joint_angles: np.ndarray          # [rad]
    joint_velocities: np.ndarray      # [rad/s]
    tip_position: np.ndarray          # [m] in C_i^s
    contact: bool
    normal_force: float               # [N]
    intersegment_yaw: float           # phi_i [rad]
    intersegment_pitch: float         # psi_i [rad]
    trunk_position: np.ndarray        # [m] in odom
    trunk_orientation: np.ndarray     # quaternion (x, y, z, w), B_i in odom
    probe_depths: np.ndarray          # [m] z in C_i^s under allocation.probe_points (first legs)


@dataclass(slots=True)
class LegCommand:
    """Leg -> simulator, the answer to the LegState of the same tick (LegCommand.msg)."""
    tick: int
    segment: int
    side: Side
    desired_joint_angles: np.ndarray  # [rad]
    desired_tip_position: np.ndarray  # [m] in C_i^s
    mode: int
    ik_clamped: bool
    kd: float = float("nan")          # K_d of eq. (1) on its motors [N m s/rad]; NaN: gait.kd


@dataclass(slots=True)
class ForeLegPosition:
    """Leg i -> leg i+1 after tick k (ForeLegPosition.msg)."""
    tick: int
    segment: int
    side: Side
    mode: int
    tip_position: np.ndarray          # [m] in the sender's C_i^s
    contact_point: np.ndarray         # [m] in the sender's C_i^s, NaN outside stance
    propulsion_distance: float        # Delta_i [m]
    heading_reference: float = float("nan")   # psi* [rad] in odom (first legs' tracker; NaN otherwise)
    speed_propulsion_distance: float = float("nan")   # the speed part of Delta_1, relayed unchanged [m]


@dataclass(slots=True)
class Contact:
    """Leg i+1 -> leg i after tick k: landings counted (Contact.msg)."""
    tick: int
    segment: int
    side: Side
    contact_count: int


@dataclass(slots=True)
class InMode4:
    """Between the coupled legs after tick k (InMode4.msg)."""
    tick: int
    segment: int
    side: Side
    in_mode_4: bool
    ready_to_leave: bool


@dataclass(slots=True)
class SteeringCommand:
    """Operator -> first legs (SteeringCommand.msg)."""
    tick: int
    command: Command
    allocation: AllocationMode
    propulsion_distance_left: float   # Delta_1 [m]
    propulsion_distance_right: float  # Delta_1 [m]
    sequence: int
    turn_rate: float = 0.0            # r* [rad/s] of the desired heading psi* (> 0: left)

    def propulsion_distance(self, side: Side) -> float:
        return self.propulsion_distance_left if side is Side.LEFT else self.propulsion_distance_right

    @property
    def speed_propulsion_distance(self) -> float:
        """The symmetric part of Delta_1: the commanded walking speed as a Delta [m]."""
        return 0.5 * (self.propulsion_distance_left + self.propulsion_distance_right)
