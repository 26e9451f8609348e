"""The leg-controller node: one instance per leg, ``/fcp/leg_L3`` (docs/graph.md).

It wraps one :class:`fcp_gait_ros.core.controller.LegController` and talks only to its
neighbours.  Subscriptions: its own ``state``; the fore leg's ``position`` (segment > 1);
the rear leg's ``contact`` (segment < N); the partner's ``in_mode_4``; ``/fcp/steering``
(segment 1).  Publications: its ``command`` (to the simulator), ``position`` (segment <
N), ``contact`` (segment > 1), ``in_mode_4``.

Lockstep: which messages tick k is computed from is decided by the pure
:class:`fcp_gait_ros.core.tickjoin.TickJoin` (the direct loop uses the same class): the
LegState of tick k is answered once the neighbour messages stamped k-1 are there (tick 0:
controller.initial_outputs, no wait) and, for the first legs, the steering for tick k;
what no later tick can use is dropped before it is decoded.  This node only decodes,
offers, and on a ready tick steps the controller and publishes: the command first (the
simulator waits for it), then the neighbour messages of tick k.  A one-shot wall-clock
timer of ``sim.neighbour_deadline_s``, armed while the join waits, lets it replace a
missing neighbour message by the latest one received (warned once per neighbour).

The node's time is the tick of its LegState, never the wall clock; it does not
subscribe to /clock (a /clock subscription per leg node would add 2N deliveries per
tick for nothing: the state already carries the stamp).

    fcp-leg L3 [--ros-args --params-file config/fcp_gait.yaml -p gait.kp:=500.0 ...]

``L3`` sets the node name ``leg_L3``, the namespace ``/fcp`` and the defaults of the
parameters ``segment`` (3) and ``side`` (L); without it, give them as ROS arguments
(``-r __node:=leg_L3 -p segment:=3 -p side:=L``).
"""
from __future__ import annotations

import sys
import time

from fcp_gait_ros.core.config import ConfigError
from fcp_gait_ros.core.controller import LegController
from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.tickjoin import ReadyTick, Source, TickJoin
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
from fcp_gait_ros.ros.topics import NAMESPACE, STEERING, leg_topic, parse_leg_name, qos

__all__ = ["LegNode", "main"]


def cdr_dt_ns(control_dt_s: float) -> int:
    """The control period in integer nanoseconds (stamps are tick * this)."""
    return int(round(control_dt_s * 1e9))

PROG = "fcp-leg"


class LegNode:
    """The leg node (composition around an rclpy Node: ``self.node``)."""

    def __init__(self, leg: str | None = None, context=None, cli_args: list[str] | None = None):
        from rclpy.node import Node

        from fcp_gait_msgs.msg import Contact, ForeLegPosition, InMode4, LegCommand, LegState, SteeringCommand
        segment0, side0 = parse_leg_name(leg) if leg else (1, Side.LEFT)
        name = leg_name(segment0, side0) if leg else "leg"
        self.node = node = Node(name, namespace=NAMESPACE, context=context, cli_args=cli_args,
                                start_parameter_services=False)
        try:
            self.cfg, extra = declare_config(node, {
                "segment": (segment0, "segment index i of this leg, 1 = head"),
                "side": (side0.value, "side of this leg: L or R")})
            segment, side_text = int(extra["segment"]), str(extra["side"]).upper()
            if side_text not in ("L", "R"):
                raise ParameterError(f"node {node.get_fully_qualified_name()}: parameter 'side': "
                                     f"expected L or R, got {extra['side']!r}")
            n = self.cfg.robot.segments
            if not 1 <= segment <= n:
                raise ParameterError(f"node {node.get_fully_qualified_name()}: parameter 'segment': "
                                     f"must be in 1..{n} (robot.segments), got {segment}")
            side = Side(side_text)
            if node.get_name() != leg_name(segment, side):
                raise ParameterError(f"node {node.get_fully_qualified_name()}: its name does not match "
                                     f"segment={segment} side={side.value} (expected {leg_name(segment, side)})")
        except Exception:
            node.destroy_node()
            raise
        self.segment, self.side, self.segments = segment, side, n
        cfg = self.cfg
        self.controller = LegController(cfg, segment, side)
        self.deadline_s = cfg.sim.neighbour_deadline_s
        self.log = node.get_logger()
        frame = leg_name(segment, side)
        q = qos()

        self.has_fore, self.has_rear, self.is_first = segment > 1, segment < n, segment == 1
        self.join = TickJoin(cfg, segment, side, self.deadline_s)

        # publishers: the messages go out as serialized CDR bytes (fcp_gait_ros/ros/cdr.py)
        self._frame = frame.encode()
        self._dt_ns = cdr_dt_ns(cfg.sim.control_dt_s)
        self.pub_command = node.create_publisher(LegCommand, leg_topic(segment, side, "command"), q)
        self.pub_in_mode_4 = node.create_publisher(InMode4, leg_topic(segment, side, "in_mode_4"), q)
        self.pub_position = self.pub_contact = None
        if self.has_rear:
            self.pub_position = node.create_publisher(ForeLegPosition, leg_topic(segment, side, "position"), q)
        if self.has_fore:
            self.pub_contact = node.create_publisher(Contact, leg_topic(segment, side, "contact"), q)

        # subscriptions: exactly the neighbours (topics.graph_spec)
        # (raw: the callbacks get the serialized bytes and decode only what they use)
        subs = []
        subs.append(node.create_subscription(LegState, leg_topic(segment, side, "state"), self._on_state, q,
                                             raw=True))
        subs.append(node.create_subscription(InMode4, leg_topic(segment, side.other, "in_mode_4"),
                                             self._on_partner, q, raw=True))
        if self.has_fore:
            subs.append(node.create_subscription(ForeLegPosition, leg_topic(segment - 1, side, "position"),
                                                 self._on_fore, q, raw=True))
        if self.has_rear:
            subs.append(node.create_subscription(Contact, leg_topic(segment + 1, side, "contact"),
                                                 self._on_rear, q, raw=True))
        if self.is_first:
            subs.append(node.create_subscription(SteeringCommand, STEERING, self._on_steering, q, raw=True))
        self.subscriptions = subs
        pubs = [self.pub_command, self.pub_in_mode_4] + [p for p in (self.pub_position, self.pub_contact) if p]
        self.ready = ReadyReporter(node, [(p, 1) for p in pubs], [(s, 1) for s in subs])

        # one-shot deadline timer, armed only while the join waits for a neighbour
        self._deadline_timer = node.create_timer(self.deadline_s, self._on_deadline)
        self._deadline_timer.cancel()
        self._timer_armed = False
        self._names = {Source.FORE: leg_name(segment - 1, side) if self.has_fore else "",
                       Source.REAR: leg_name(segment + 1, side) if self.has_rear else "",
                       Source.PARTNER: leg_name(segment, side.other), Source.STEERING: "operator"}

    @property
    def ticks_done(self) -> int:
        return self.join.ticks_done

    @property
    def late_neighbours(self) -> dict[str, int]:
        """Ticks answered with a neighbour's latest message instead of its missing one."""
        return self.join.late

    # ------------------------------------------------------------------ callbacks
    # Every callback receives serialized bytes; what the join cannot use any more (older
    # than what the next tick needs) is dropped before it is decoded.  The state is
    # decoded only when its tick is answered.
    def _on_state(self, data: bytes) -> None:
        self._offer(Source.STATE, data, None)

    def _on_fore(self, data: bytes) -> None:
        self._offer(Source.FORE, data, cdr.decode_fore_position)

    def _on_rear(self, data: bytes) -> None:
        self._offer(Source.REAR, data, cdr.decode_contact)

    def _on_partner(self, data: bytes) -> None:
        self._offer(Source.PARTNER, data, cdr.decode_in_mode_4)

    def _on_steering(self, data: bytes) -> None:
        self._offer(Source.STEERING, data, cdr.decode_steering)

    def _offer(self, source: Source, data: bytes, decode) -> None:
        tick = cdr.tick_of(data)
        join = self.join
        if not join.wants(source, tick):
            return
        ready = join.offer(source, tick, data if decode is None else decode(data), now=time.monotonic())
        if ready is not None:
            self._answer(ready)
        elif join.waiting and not self._timer_armed:
            self._deadline_timer.reset()
            self._timer_armed = True

    def _on_deadline(self) -> None:
        self._deadline_timer.cancel()
        self._timer_armed = False
        ready = self.join.expire(time.monotonic())
        if ready is not None:
            self._answer(ready)
        elif self.join.waiting:                 # woke a little early: wait the rest
            self._deadline_timer.reset()
            self._timer_armed = True

    # ------------------------------------------------------------------ a ready tick
    def _answer(self, ready: ReadyTick) -> None:
        if self._timer_armed:
            self._deadline_timer.cancel()
            self._timer_armed = False
        k = ready.tick
        for source in ready.replaced:
            if self.join.late[source.label] == 1:
                wanted = TickJoin.wanted_tick(source, k)
                self.log.warning(f"tick {k}: no {source.label} message of tick {wanted} from "
                                 f"{self._names[source]} within {self.deadline_s} s; using the "
                                 "latest one it sent (warned once per neighbour)")
        state = cdr.decode_leg_state(ready.state)
        command, out = self.controller.step(state, ready.inputs)
        # the simulator's critical path first
        stamp, frame = k * self._dt_ns, self._frame
        self.pub_command.publish(cdr.encode_leg_command(command, stamp, frame))
        self.pub_in_mode_4.publish(cdr.encode_in_mode_4(out.in_mode_4, stamp, frame))
        if self.pub_position is not None:
            self.pub_position.publish(cdr.encode_fore_position(out.fore_position, stamp, frame))
        if self.pub_contact is not None:
            self.pub_contact.publish(cdr.encode_contact(out.contact, stamp, frame))

    def destroy(self) -> None:
        self.node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    import argparse
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=PROG, description="One leg-controller node of the FCP graph.")
    parser.add_argument("leg", nargs="?", help="which leg, e.g. L3 or leg_R10 (sets name, segment, side)")
    args = parser.parse_args(own)
    die_with_parent()
    stop = StopFlag().install()
    try:
        context = init_context(["fcp-leg"] + ros_args)
    except Exception as exc:
        return fail(PROG, f"bad ROS arguments: {exc}")
    leg = executor = None
    try:
        try:
            leg = LegNode(args.leg, context=context)
        except (ParameterError, ConfigError, ValueError) as exc:
            return fail(PROG, str(exc))
        executor = make_executor(context)
        executor.add_node(leg.node)
        leg.log.info(f"up: segment {leg.segment}, side {leg.side.value}; waiting for states")
        spin_until(executor, lambda: stop.stopped, context=context)
        leg.log.info(f"stopping ({stop.reason}) after {leg.ticks_done} ticks")
    finally:
        shutdown(executor, [leg.destroy] if leg is not None else [], context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
