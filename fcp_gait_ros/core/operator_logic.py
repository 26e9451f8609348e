"""The operator's logic (sections V.A, V.B, VI.B): teleop words and Twists to steering.

The operator node (fcp_gait_ros/ros/operator_node.py) and the ``direct`` layout both use
:class:`Operator`; it never reads a clock: the tick is passed in.  No rclpy or pybullet.
"""
from __future__ import annotations

import math

from fcp_gait_ros.core.allocation import parse_command, steering_for
from fcp_gait_ros.core.messages import Command, SteeringCommand

__all__ = ["Operator", "Rejected", "twist_to_command"]


class Rejected(ValueError):
    """A teleop input that was refused; the last valid command stays in force."""


def twist_to_command(linear_x: float, angular_z: float, deadband: float) -> Command:
    """teleop_twist_keyboard convention: angular.z > 0 turns left, < 0 right, else
    linear.x > 0 walks forward and anything else stops."""
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise Rejected(f"Twist with a non-finite value (linear.x={linear_x}, angular.z={angular_z})")
    if angular_z > deadband:
        return Command.LEFT
    if angular_z < -deadband:
        return Command.RIGHT
    return Command.FORWARD if linear_x > deadband else Command.STOP


class Operator:
    """Current command and the SteeringCommand it means, tick by tick."""

    def __init__(self, cfg):
        self.gait = cfg.gait
        self.command = parse_command(cfg.operator.initial_command)
        self.sequence = 0
        self.twist_deadband = cfg.operator.twist_deadband

    def set_command(self, command: Command) -> bool:
        """Make ``command`` current; True if it changed."""
        if command == self.command:
            return False
        self.command, self.sequence = command, self.sequence + 1
        return True

    def handle_word(self, word: str) -> bool:
        try:
            return self.set_command(parse_command(word))
        except ValueError as exc:
            raise Rejected(str(exc)) from None

    def handle_twist(self, linear_x: float, angular_z: float) -> bool:
        return self.set_command(twist_to_command(linear_x, angular_z, self.twist_deadband))

    def steering(self, tick: int) -> SteeringCommand:
        return steering_for(self.gait, self.command, tick, self.sequence)
