"""The operator node ``/fcp/operator``: teleop words and Twists to the first legs' steering.

Subscribes ``/fcp/teleop`` (std_msgs/String: forward, left, right, stop, or
``twist:LINEAR_X,ANGULAR_Z``), ``/cmd_vel``
(geometry_msgs/Twist, teleop_twist_keyboard's convention) and ``/clock``; on the /clock
of tick k it publishes the SteeringCommand for tick k on ``/fcp/steering``
(``Operator.steering(k)``, sections V.A/V.B).  A word takes effect from the next tick;
``word@TICK`` (how fcp-launch sends a scenario's schedule, a few ticks ahead) takes
effect exactly from tick TICK (also ``twist:LINEAR_X,ANGULAR_Z@TICK``, a scenario's timed
Twist), like the direct layout's schedule, whatever the arrival
time of the message relative to /clock (a ``word@TICK`` that arrives after tick TICK's
steering went out takes effect at the next tick and is counted as ``late``).  An input that is refused (unknown word,
NaN in a Twist) is logged as a warning (at most one line per second, with a count of
the ones not shown) and the last valid command stays in force.  ``/fcp/operator/status``
(std_msgs/String, JSON) carries the current command on every accepted input, on every
refusal and about once per second::

    {"command": "left", "sequence": 2, "since_tick": 1000, "tick": 1203,
     "accepted": 3, "rejected": 1, "last_error": "..."}

``since_tick`` is the first tick whose steering carries the command (the tick after
the last /clock seen when it arrived).
"""
from __future__ import annotations

import bisect
import json
import math
import sys
import time

from fcp_gait_ros.core.config import ConfigError
from fcp_gait_ros.core.messages import Command
from fcp_gait_ros.core.operator_logic import Operator, Rejected, TwistInput, parse_input, twist_text
from fcp_gait_ros.ros import cdr
from fcp_gait_ros.ros.common import (
    ReadyReporter,
    StopFlag,
    die_with_parent,
    fail,
    init_context,
    make_executor,
    shutdown,
    spin_until,
    split_ros_args,
)
from fcp_gait_ros.ros.params import ParameterError, declare_config
from fcp_gait_ros.ros.topics import CLOCK, CMD_VEL, NAMESPACE, OPERATOR_NODE, OPERATOR_STATUS, STEERING, TELEOP, qos

__all__ = ["OperatorNode", "main", "command_word"]

PROG = "fcp-operator"
WORDS = {Command.FORWARD: "forward", Command.LEFT: "left", Command.RIGHT: "right", Command.STOP: "stop"}


def command_word(command: Command) -> str:
    return WORDS[Command(command)]


def _input_text(item) -> str:
    return twist_text(item) if isinstance(item, TwistInput) else command_word(item)


class OperatorNode:
    def __init__(self, context=None, cli_args: list[str] | None = None, status_period_s: float = 1.0):
        from geometry_msgs.msg import Twist
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from fcp_gait_msgs.msg import SteeringCommand
        self.node = node = Node(OPERATOR_NODE, namespace=NAMESPACE, context=context, cli_args=cli_args,
                                start_parameter_services=False)
        try:
            self.cfg, _ = declare_config(node)
        except Exception:
            node.destroy_node()
            raise
        self.log = node.get_logger()
        self.operator = Operator(self.cfg)
        self.stamps = cdr.StampMaker(self.cfg.sim.control_dt_s)
        q = qos()
        self.pub_steering = node.create_publisher(SteeringCommand, STEERING, q)   # bytes: ros/cdr.py
        self.pub_status = node.create_publisher(String, OPERATOR_STATUS, q)
        self._m_status = String()
        self.sub_teleop = node.create_subscription(String, TELEOP, self._on_teleop, q)
        self.sub_twist = node.create_subscription(Twist, CMD_VEL, self._on_twist, q)
        self.sub_clock = node.create_subscription(Clock, CLOCK, self._on_clock, q)
        self.ready = ReadyReporter(node, [(self.pub_steering, 2)], [(self.sub_clock, 1)])
        self.tick: int | None = None          # last /clock tick seen
        self.since_tick = 0
        self.accepted = self.rejected = 0
        self.pending: list[tuple[int, int, Command]] = []   # (tick, arrival, command) of word@TICK inputs
        self.late = 0
        self.last_error = ""
        self._warn_last = -math.inf
        self._warn_suppressed = 0
        self._status_timer = node.create_timer(status_period_s, self.publish_status)

    # ------------------------------------------------------------------ inputs
    def _accept(self, changed: bool) -> None:
        self.accepted += 1
        if changed:
            self.since_tick = 0 if self.tick is None else self.tick + 1
            self.log.info(f"command {command_word(self.operator.command)} (sequence "
                          f"{self.operator.sequence}) from tick {self.since_tick}")
        self.publish_status()

    def _reject(self, what: str) -> None:
        self.rejected += 1
        self.last_error = what
        now = time.monotonic()
        if now - self._warn_last >= 1.0:
            extra = f" ({self._warn_suppressed} more refused since the last warning)" if self._warn_suppressed else ""
            self.log.warning(f"refused: {what}; keeping '{command_word(self.operator.command)}'{extra}")
            self._warn_last, self._warn_suppressed = now, 0
        else:
            self._warn_suppressed += 1
        self.publish_status()

    def _on_teleop(self, msg) -> None:
        text = msg.data
        if "@" in text:
            self._on_scheduled(text)
            return
        try:
            changed = self.operator.apply(parse_input(text))
        except Rejected as exc:
            self._reject(str(exc))
            return
        self._accept(changed)

    def _on_scheduled(self, text: str) -> None:
        """``word@TICK``: the command from tick TICK on (the launcher's scenario schedule)."""
        word, _, tick_text = text.partition("@")
        try:
            command = parse_input(word)
        except Rejected as exc:
            self._reject(str(exc))
            return
        try:
            tick = int(tick_text.strip())
            if tick < 0:
                raise ValueError
        except ValueError:
            self._reject(f"bad tick in {text!r} (expected word@TICK)")
            return
        self.accepted += 1
        if self.tick is not None and tick <= self.tick:
            # its tick's steering is already out: take it from the next tick, and say so
            self.late += 1
            self.log.warning(f"'{text}' arrived after tick {self.tick}; it takes effect at tick {self.tick + 1}")
            tick = self.tick + 1
        bisect.insort(self.pending, (tick, self.accepted, command))
        self.publish_status()

    def _apply_pending(self, k: int) -> None:
        pending = self.pending
        changed = False
        while pending and pending[0][0] <= k:
            _, _, command = pending.pop(0)
            try:
                applied = self.operator.apply(command)
            except Rejected as exc:
                self._reject(str(exc))
                continue
            if applied:
                self.since_tick = k
                changed = True
                self.log.info(f"command {_input_text(command)} (sequence {self.operator.sequence}) "
                              f"from tick {k} (scheduled)")
        if changed:
            self.publish_status()

    def _on_twist(self, msg) -> None:
        try:
            changed = self.operator.handle_twist(float(msg.linear.x), float(msg.angular.z))
        except Rejected as exc:
            self._reject(str(exc))
            return
        self._accept(changed)

    def _on_clock(self, msg) -> None:
        k = self.stamps.tick_of(msg.clock)
        if self.pending:
            self._apply_pending(k)
        self.tick = k
        self.pub_steering.publish(cdr.encode_steering(self.operator.steering(k), k * self.stamps.dt_ns))

    def status(self) -> dict:
        return {"command": command_word(self.operator.command), "sequence": self.operator.sequence,
                "since_tick": self.since_tick, "tick": self.tick, "accepted": self.accepted,
                "rejected": self.rejected, "last_error": self.last_error,
                "speed_mps": self.operator.speed, "turn_rate_rad_per_s": self.operator.rate,
                "pending": [[t, _input_text(c)] for t, _, c in self.pending[:5]], "late": self.late}

    def publish_status(self) -> None:
        self._m_status.data = json.dumps(self.status())
        self.pub_status.publish(self._m_status)

    def destroy(self) -> None:
        self.node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    import argparse
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    argparse.ArgumentParser(prog=PROG, description="The operator node of the FCP graph.").parse_args(own)
    die_with_parent()
    stop = StopFlag().install()
    context = init_context(["fcp-operator"] + ros_args)
    op = executor = None
    try:
        try:
            op = OperatorNode(context=context)
        except (ParameterError, ConfigError, ValueError) as exc:
            return fail(PROG, str(exc))
        executor = make_executor(context)
        executor.add_node(op.node)
        op.log.info(f"up: command '{command_word(op.operator.command)}'")
        spin_until(executor, lambda: stop.stopped, context=context)
    finally:
        shutdown(executor, [op.destroy] if op is not None else [], context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
