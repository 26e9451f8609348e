"""The operator's logic (sections V.A, V.B, VI.B): teleop words and Twists to steering.

The operator node (fcp_gait_ros/ros/operator_node.py) and the ``direct`` layout both use
:class:`Operator`; it never reads a clock: the tick is passed in.  No rclpy or pybullet.

Paper (``gait.steering.heading_tracking: false``): four commands, each a fixed
allocation and Delta_1 per side (VI.B); a Twist is read as one of the four words.

Ours (heading tracking, docs/paper-notes.md "Heading tracking"): the operator holds a
desired speed [m/s] and turn rate r* [rad/s].  The words are shortcuts: forward =
(operator.default_speed_mps, 0), left / right = (default speed, +-gait.steering.
turn_rate_rad_per_s), stop = (0, 0).  A Twist sets them proportionally
(:func:`fcp_gait_ros.core.steering.twist_targets`: linear.x clamped to the measured
speed table's range, angular.z to +-max_turn_rate_rad_per_s).  The steering message
carries the speed as the symmetric Delta_1 (both sides equal, the speed table
interpolated) and r*; the first legs make the asymmetry (core/steering.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fcp_gait_ros.core.allocation import parse_command, steering_for
from fcp_gait_ros.core.messages import AllocationMode, Command, SteeringCommand
from fcp_gait_ros.core.steering import TwistRejected, speed_to_delta, twist_targets

__all__ = ["Operator", "Rejected", "TwistInput", "twist_to_command", "parse_twist_text", "twist_text",
           "parse_input"]


class Rejected(ValueError):
    """A teleop input that was refused; the last valid command stays in force."""


@dataclass(frozen=True)
class TwistInput:
    """A Twist's two used fields (a scenario's timed Twist, a /cmd_vel message)."""
    linear_x: float      # [m/s]
    angular_z: float     # [rad/s], > 0 left


def twist_text(twist: TwistInput) -> str:
    """``twist:LINEAR_X,ANGULAR_Z`` with the floats' exact repr (``twist:...@TICK`` on
    /fcp/teleop is how the launcher schedules a scenario's timed Twist)."""
    return f"twist:{twist.linear_x!r},{twist.angular_z!r}"


def parse_twist_text(text: str) -> TwistInput:
    """The inverse of :func:`twist_text`; Rejected for anything else."""
    head, _, body = text.strip().partition(":")
    parts = body.split(",")
    if head != "twist" or len(parts) != 2:
        raise Rejected(f"bad twist text {text!r} (expected twist:LINEAR_X,ANGULAR_Z)")
    try:
        return TwistInput(float(parts[0]), float(parts[1]))
    except ValueError:
        raise Rejected(f"bad number in {text!r} (expected twist:LINEAR_X,ANGULAR_Z)") from None


def parse_input(text: str) -> Command | TwistInput:
    """A teleop text: a word (forward, left, right, stop) or ``twist:LINEAR_X,ANGULAR_Z``;
    Rejected otherwise."""
    if text.strip().startswith("twist:"):
        return parse_twist_text(text)
    try:
        return parse_command(text)
    except ValueError as exc:
        raise Rejected(str(exc)) from None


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


def _command_of(speed: float, rate: float) -> Command:
    if speed <= 0.0:
        return Command.STOP
    return Command.LEFT if rate > 0.0 else Command.RIGHT if rate < 0.0 else Command.FORWARD


class Operator:
    """Current command (and, tracking, speed and turn rate) and the SteeringCommand it
    means, tick by tick."""

    def __init__(self, cfg):
        self.gait, op = cfg.gait, cfg.operator
        self.tracking = cfg.gait.steering.heading_tracking
        self.twist_deadband = op.twist_deadband
        self.default_speed = op.default_speed_mps
        self.reject_linear, self.reject_angular = op.twist_reject_linear_mps, op.twist_reject_angular_rad_per_s
        self.sequence = 0
        self.command = Command.STOP
        self.speed, self.rate = 0.0, 0.0
        self._set(*self._word_targets(parse_command(op.initial_command)))
        self.sequence = 0

    def _word_targets(self, command: Command) -> tuple[Command, float, float]:
        rate = self.gait.steering.turn_rate_rad_per_s
        speed = 0.0 if command is Command.STOP else self.default_speed
        turn = {Command.LEFT: rate, Command.RIGHT: -rate}.get(command, 0.0)
        return command, speed, turn

    def _set(self, command: Command, speed: float, rate: float) -> bool:
        if (command, speed, rate) == (self.command, self.speed, self.rate):
            return False
        self.command, self.speed, self.rate = command, speed, rate
        self.sequence += 1
        return True

    def set_command(self, command: Command) -> bool:
        """Make ``command`` current (with its default speed and rate); True if it changed."""
        return self._set(*self._word_targets(Command(command)))

    def handle_word(self, word: str) -> bool:
        try:
            return self.set_command(parse_command(word))
        except ValueError as exc:
            raise Rejected(str(exc)) from None

    def handle_twist(self, linear_x: float, angular_z: float) -> bool:
        """A /cmd_vel Twist; Rejected (the last command kept) if non-finite or absurd."""
        s = self.gait.steering
        try:
            speed, rate = twist_targets(linear_x, angular_z, deadband=self.twist_deadband,
                                        max_linear=s.speed_range_mps[1], max_angular=s.max_turn_rate_rad_per_s,
                                        min_speed=s.speed_range_mps[0], turn_speed=self.default_speed,
                                        reject_linear=self.reject_linear, reject_angular=self.reject_angular)
        except TwistRejected as exc:
            raise Rejected(str(exc)) from None
        if not self.tracking:       # the paper: one of the four words
            return self._set(*self._word_targets(twist_to_command(linear_x, angular_z, self.twist_deadband)))
        return self._set(_command_of(speed, rate), speed, rate)

    def restore(self, command: Command, sequence: int, speed: float | None = None,
                rate: float | None = None) -> None:
        """Take up a latched command in force (a restarted operator): the command, its
        sequence number and, tracking, its speed and turn rate (the word's defaults if
        absent).  Rejected if the speed or rate is not a finite number."""
        _, word_speed, word_rate = self._word_targets(Command(command))
        speed = word_speed if speed is None else float(speed)
        rate = word_rate if rate is None else float(rate)
        if not (math.isfinite(speed) and math.isfinite(rate)):
            raise Rejected(f"latched speed {speed} / turn rate {rate} not finite")
        self.command, self.speed, self.rate, self.sequence = Command(command), speed, rate, int(sequence)

    def apply(self, item) -> bool:
        """A scheduled input: a Command or a :class:`TwistInput`."""
        if isinstance(item, TwistInput):
            return self.handle_twist(item.linear_x, item.angular_z)
        return self.set_command(item)

    def steering(self, tick: int) -> SteeringCommand:
        if not self.tracking:
            s = steering_for(self.gait, self.command, tick, self.sequence)
            s.turn_rate = self.rate
            return s
        st = self.gait.steering
        delta = speed_to_delta(self.speed, st.speed_table_mps, st.speed_table_delta_m)
        alloc = AllocationMode.FORWARD
        if st.turn_allocation and self.rate != 0.0:
            alloc = AllocationMode.LEFT if self.rate > 0.0 else AllocationMode.RIGHT
        return SteeringCommand(tick=tick, command=self.command, allocation=alloc,
                               propulsion_distance_left=delta, propulsion_distance_right=delta,
                               sequence=self.sequence, turn_rate=self.rate)
