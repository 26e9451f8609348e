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

Plain words on /fcp/teleop and Twists on /cmd_vel pass a token bucket of INPUT_BURST
messages refilled at INPUT_RATE_HZ per topic; what a flood sends beyond it is refused as
``flood`` (counted per reason in the status's ``rejected_by``; the warnings stay at one
line per second and the status goes out at most STATUS_MIN_PERIOD_S apart for
refusals), so a flood of 1000 messages/s costs the lockstep nothing but the callbacks.
``word@TICK`` (the launcher's schedule) is not limited.  What passes the bucket is input
like any other: a flood of valid words changes the command as often as it lets through.

The command in force is latched: every change (and every scheduled command it holds)
goes out on ``/fcp/operator/command`` (std_msgs/String JSON, reliable, transient local,
depth 1), which the launcher keeps and republishes, so that a restarted operator
(``fcp-operator --restore``) takes up the command, its sequence number and the pending
schedule before it announces itself ready: its steering is what the dead one's would
have been.
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import sys
import time

from geometry_msgs.msg import Twist
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from fcp_gait_msgs.msg import SteeringCommand
from fcp_gait_ros.core.config import ConfigError
from fcp_gait_ros.core.faults import FaultPlan
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import Command
from fcp_gait_ros.core.operator_logic import Operator, Rejected, TwistInput, parse_input, twist_text
from fcp_gait_ros.core.options import resolve_scenario
from fcp_gait_ros.core.scenario import ScenarioError
from fcp_gait_ros.ros import cdr
from fcp_gait_ros.ros.common import (
    ReadyReporter,
    StopFlag,
    die_with_parent,
    exit_process,
    fail,
    init_context,
    make_executor,
    prepare_start,
    shutdown,
    spin_until,
    split_ros_args,
)
from fcp_gait_ros.ros.params import ParameterError, declare_config
from fcp_gait_ros.ros.topics import (
    CLOCK,
    CMD_VEL,
    NAMESPACE,
    OPERATOR_COMMAND,
    OPERATOR_NODE,
    OPERATOR_STATUS,
    STEERING,
    TELEOP,
    clock_qos,
    latched_qos,
    qos,
)

__all__ = ["OperatorNode", "main", "command_word", "INPUT_RATE_HZ", "INPUT_BURST", "RESTORE_TIMEOUT_S"]

PROG = "fcp-operator"
#: Teleop input (per topic) beyond a burst of INPUT_BURST messages refilled at
#: INPUT_RATE_HZ is a flood and refused (a keyboard repeats at about 30 per second).
INPUT_RATE_HZ = 50.0
INPUT_BURST = 50.0
#: Refusals publish the status at most this often [s].
STATUS_MIN_PERIOD_S = 0.2
#: How long a restarted operator waits for the latched command before it gives up [s].
RESTORE_TIMEOUT_S = 10.0
WORDS = {Command.FORWARD: "forward", Command.LEFT: "left", Command.RIGHT: "right", Command.STOP: "stop"}


def command_word(command: Command) -> str:
    return WORDS[Command(command)]


def _input_text(item) -> str:
    return twist_text(item) if isinstance(item, TwistInput) else command_word(item)


#: The message types of the operator node.
_OPERATOR_TYPES = (SteeringCommand, String, Twist, Clock)


def prepare() -> None:
    """What the operator's start does without an rclpy context, done ahead (common.prepare_start)."""
    prepare_start(_OPERATOR_TYPES)


class OperatorNode:
    def __init__(self, context=None, cli_args: list[str] | None = None, status_period_s: float = 1.0,
                 restore: bool = False, scenario=None):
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
        self.pub_command = node.create_publisher(String, OPERATOR_COMMAND, latched_qos())
        self._m_status, self._m_command = String(), String()
        self.sub_teleop = node.create_subscription(String, TELEOP, self._on_teleop, q)
        self.sub_twist = node.create_subscription(Twist, CMD_VEL, self._on_twist, q)
        self.sub_clock = node.create_subscription(Clock, CLOCK, self._on_clock, clock_qos())  # tick 0 kept
        self.restoring = restore
        self.restored_from: dict | None = None
        self.sub_restore = None
        if restore:
            self.sub_restore = node.create_subscription(String, OPERATOR_COMMAND, self._on_restore, latched_qos())
        readers = 2
        if scenario is not None:                  # a first leg lost from the start reads nothing
            plan = FaultPlan.from_scenario(self.cfg, scenario)
            readers = sum(1 for side in Side if not ((o := plan.leg_outage(1, side, 0)) and o.for_good))
        self.ready = ReadyReporter(node, [(self.pub_steering, readers)], [(self.sub_clock, 1)],
                                   also=lambda: not self.restoring)
        self.tick: int | None = None          # last /clock tick seen
        self.since_tick = 0
        self.accepted = self.rejected = 0
        self.pending: list[tuple[int, int, Command]] = []   # (tick, arrival, command) of word@TICK inputs
        self.late = 0
        self.last_error = ""
        self.rejected_by: dict[str, int] = {}
        self._warn_last = -math.inf
        self._warn_suppressed = 0
        self._status_last = -math.inf
        self._bucket = {TELEOP: [INPUT_BURST, time.monotonic()], CMD_VEL: [INPUT_BURST, time.monotonic()]}
        self._status_timer = node.create_timer(status_period_s, self.publish_status)
        self._restore_deadline = time.monotonic() + RESTORE_TIMEOUT_S
        if not restore:
            self.publish_command()

    # ------------------------------------------------------------------ inputs
    def _accept(self, changed: bool) -> None:
        self.accepted += 1
        if changed:
            self.since_tick = 0 if self.tick is None else self.tick + 1
            self.log.info(f"command {command_word(self.operator.command)} (sequence "
                          f"{self.operator.sequence}) from tick {self.since_tick}")
            self.publish_command()
        self.publish_status()

    def _reject(self, what: str, reason: str = "invalid") -> None:
        self.rejected += 1
        self.rejected_by[reason] = self.rejected_by.get(reason, 0) + 1
        self.last_error = what
        now = time.monotonic()
        if now - self._warn_last >= 1.0:
            extra = f" ({self._warn_suppressed} more refused since the last warning)" if self._warn_suppressed else ""
            self.log.warning(f"refused: {what}; keeping '{command_word(self.operator.command)}'{extra}")
            self._warn_last, self._warn_suppressed = now, 0
        else:
            self._warn_suppressed += 1
        if reason != "flood" or now - self._status_last >= STATUS_MIN_PERIOD_S:
            self.publish_status()

    def _flooded(self, topic: str) -> bool:
        """Take a token of ``topic``'s bucket; True (and refused) when there is none."""
        bucket = self._bucket[topic]
        now = time.monotonic()
        bucket[0] = min(INPUT_BURST, bucket[0] + (now - bucket[1]) * INPUT_RATE_HZ)
        bucket[1] = now
        if bucket[0] < 1.0:
            self._reject(f"flood on {topic} (more than {INPUT_RATE_HZ:g} messages/s)", "flood")
            return True
        bucket[0] -= 1.0
        return False

    def _on_teleop(self, msg) -> None:
        text = msg.data
        if "@" not in text and self._flooded(TELEOP):
            return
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
        self.publish_command()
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
            self.publish_command()
            self.publish_status()

    def _on_twist(self, msg) -> None:
        if self._flooded(CMD_VEL):
            return
        try:
            changed = self.operator.handle_twist(float(msg.linear.x), float(msg.angular.z))
        except Rejected as exc:
            self._reject(str(exc))
            return
        self._accept(changed)

    def _on_restore(self, msg) -> None:
        """A restarted operator takes up the latched command in force (once)."""
        if not self.restoring:
            return
        try:
            st = json.loads(msg.data)
            command = parse_input(st["command"])
            if isinstance(command, TwistInput):
                raise ValueError("the command in force must be a word")
            sequence, since = int(st["sequence"]), int(st["since_tick"])
            pending = [(int(t), int(a), parse_input(w)) for t, a, w in st.get("pending", [])]
            self.operator.restore(command, sequence, st.get("speed_mps"), st.get("turn_rate_rad_per_s"))
        except (ValueError, KeyError, TypeError, Rejected) as exc:
            self._reject(f"latched command not usable: {exc}")
            return
        self.since_tick = since
        self.pending = sorted(pending)
        self.accepted = max(self.accepted, int(st.get("accepted", 0)))
        self.restoring = False
        self.restored_from = st
        self.log.info(f"restored the command in force: {command_word(command)} (sequence {sequence}, since "
                      f"tick {since}), {len(pending)} scheduled")
        self.publish_command()
        self.publish_status()

    def check_restore(self) -> None:
        """Give up waiting for the latched command after RESTORE_TIMEOUT_S."""
        if self.restoring and time.monotonic() > self._restore_deadline:
            self.restoring = False
            self.log.error(f"no latched command on {OPERATOR_COMMAND} within {RESTORE_TIMEOUT_S:.0f} s; "
                           f"starting with '{command_word(self.operator.command)}'")

    def _on_clock(self, msg) -> None:
        if self.restoring:
            return                                 # not ready: no steering before the command is restored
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
                "pending": [[t, _input_text(c)] for t, _, c in self.pending[:5]], "late": self.late,
                "rejected_by": dict(self.rejected_by), "restored": self.restored_from is not None}

    def publish_status(self) -> None:
        self.check_restore()
        self._status_last = time.monotonic()
        self._m_status.data = json.dumps(self.status())
        self.pub_status.publish(self._m_status)

    def publish_command(self) -> None:
        """The latched command in force (module docstring)."""
        self._m_command.data = json.dumps({
            "command": command_word(self.operator.command), "sequence": self.operator.sequence,
            "since_tick": self.since_tick, "accepted": self.accepted,
            "speed_mps": self.operator.speed, "turn_rate_rad_per_s": self.operator.rate,
            "pending": [[t, a, _input_text(c)] for t, a, c in self.pending]})
        self.pub_command.publish(self._m_command)

    def destroy(self) -> None:
        self.node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=PROG, description="The operator node of the FCP graph.")
    parser.add_argument("--restore", action="store_true",
                        help=f"a restarted operator: take up the command in force latched on {OPERATOR_COMMAND}")
    parser.add_argument("--scenario", default=None, metavar="FILE",
                        help="the run's scenario: a first leg lost from the start is not waited for")
    args = parser.parse_args(own)
    scenario = None
    if args.scenario is not None:
        try:
            scenario = resolve_scenario(args.scenario)
        except ScenarioError as exc:
            return fail(PROG, str(exc))
    die_with_parent()
    stop = StopFlag().install()
    context = init_context(["fcp-operator"] + ros_args)
    op = executor = None
    try:
        try:
            op = OperatorNode(context=context, restore=args.restore, scenario=scenario)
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
    exit_process(main())   # no interpreter teardown (common.exit_process)
