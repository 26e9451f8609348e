"""The leg-controller node: one instance per leg, ``/fcp/leg_L3`` (docs/graph.md).

It wraps one :class:`fcp_gait_ros.core.controller.LegController` and talks only to its
neighbours.  Subscriptions: its own ``state``; the fore leg's ``command`` (segment > 1),
for the ForeLegPosition it carries (``sim.fore_position: in_command``; with ``topic`` the
fore leg's ``position``); the rear leg's ``contact`` (segment < N); the partner's
``in_mode_4``; ``/fcp/steering`` (segment 1).  Publications: its ``command`` (to the
simulator and, with its position, to the rear leg), ``position`` (segment < N, with
``sim.fore_position: topic`` only), ``contact`` (segment > 1), ``in_mode_4``.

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

Faults (docs/graph.md, "Failure model").  Every message is checked before it is offered
(core/validate.py: a state for another leg, a non-finite value, a sender that is not the
expected neighbour, a stamp that does not match its tick or lies in the future); a
refused message is counted, warned about once per reason and second, and never used; the
counts go out on ``/fcp/rejections`` (JSON, at most every 0.2 s) for the run summary.
With ``--scenario FILE`` the node reads the run's fault plan (core/faults.py): it
subscribes to the legs it relays to around a planned absent neighbour, does not wait for
that neighbour, and does not compute the ticks of its own outages.  A node that joins
late (a restarted process: its first tick is not 0) rebuilds its automaton from what it
observes at that tick (LegController.rebuild); one that was stopped resumes.

    fcp-leg L3 [R3 ...] [--scenario FILE] [--ros-args --params-file config/fcp_gait.yaml -p gait.kp:=500.0 ...]
    fcp-leg --spare [--ros-args ...]      # a warm spare: waits on stdin to become a leg (ros/spare.py)

``L3`` sets the node name ``leg_L3``, the namespace ``/fcp`` and the defaults of the
parameters ``segment`` (3) and ``side`` (L); without it, give them as ROS arguments
(``-r __node:=leg_L3 -p segment:=3 -p side:=L``).  Several legs (the launcher's
``groups:K`` layout) are several nodes in this one process, under one executor.

``--spare`` (the launcher's warm spare, docs/graph.md "Failure model"): the process does
the slow part of a start ahead and waits on stdin for the line that names its leg(s) and
their arguments; from then on it is that leg process, its output appended to the leg's
log.  The node itself is the same :class:`LegNode`: the rejoin is that of a fresh process.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
from pathlib import Path

from rclpy.node import Node
from std_msgs.msg import String

from fcp_gait_msgs.msg import Contact, ForeLegPosition, InMode4, LegCommand, LegState, SteeringCommand
from fcp_gait_ros.core import validate
from fcp_gait_ros.core.config import ConfigError
from fcp_gait_ros.core.controller import LegController
from fcp_gait_ros.core.faults import FaultPlan, fore_relay, rear_relay
from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.lockstep import leg_ids, on_change, position_in_command
from fcp_gait_ros.core.options import resolve_scenario
from fcp_gait_ros.core.scenario import ScenarioError
from fcp_gait_ros.core.tickjoin import Outbox, ReadyTick, Source, TickJoin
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
from fcp_gait_ros.ros.spare import READY_TEXT, HandoffError, LineReader, decode_handoff
from fcp_gait_ros.ros.topics import (
    FAULTS,
    NAMESPACE,
    REJECTIONS,
    STEERING,
    latched_qos,
    leg_topic,
    on_change_qos,
    parse_leg_name,
    qos,
)

__all__ = ["LegNode", "main", "RejectionReporter"]

#: How often at most a node publishes its refusal counts on /fcp/rejections [s].
REJECTION_REPORT_PERIOD_S = 0.2
_DECODE_ERRORS = (ValueError, struct.error, IndexError, UnicodeDecodeError)


def cdr_dt_ns(control_dt_s: float) -> int:
    """The control period in integer nanoseconds (stamps are tick * this)."""
    return int(round(control_dt_s * 1e9))

PROG = "fcp-leg"


class LegNode:
    """The leg node (composition around an rclpy Node: ``self.node``)."""

    def __init__(self, leg: str | None = None, context=None, cli_args: list[str] | None = None,
                 scenario=None):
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
            self.plan = FaultPlan.from_scenario(self.cfg, scenario) if scenario is not None else FaultPlan()
        except Exception:
            node.destroy_node()
            raise
        self.segment, self.side, self.segments = segment, side, n
        cfg = self.cfg
        self.controller = LegController(cfg, segment, side)
        self.deadline_s = cfg.sim.neighbour_deadline_s
        self.log = node.get_logger()
        frame = leg_name(segment, side)
        q, q_change = qos(), on_change_qos()

        self.has_fore, self.has_rear, self.is_first = segment > 1, segment < n, segment == 1
        #: messages on change (core/tickjoin.py): Contact and In-Mode-4 when they change, read
        #: at the stamps the simulator announces; every tick with a fault plan
        self.on_change = on_change(cfg, self.plan)
        self.join = join = TickJoin(cfg, segment, side, self.deadline_s, plan=self.plan, announced=self.on_change)
        #: the position for the rear leg rides in the command (no position topic)
        self.carried = carried = position_in_command(cfg)
        self.outbox = Outbox(cfg, segment, side, every_tick=not self.on_change, position_in_command=carried)
        self.rejections = validate.Rejections(self._warn_refused)
        self._state_check = (segment, side)
        self._lower, self._upper = cfg.robot.joint_lower_rad, cfg.robot.joint_upper_rad

        # publishers: the messages go out as serialized CDR bytes (fcp_gait_ros/ros/cdr.py)
        self._frame = frame.encode()
        self._dt_ns = cdr_dt_ns(cfg.sim.control_dt_s)
        self.pub_command = node.create_publisher(LegCommand, leg_topic(segment, side, "command"), q)
        self.pub_in_mode_4 = node.create_publisher(InMode4, leg_topic(segment, side, "in_mode_4"), q_change)
        self.pub_position = self.pub_contact = None
        if self.has_rear and not carried:
            self.pub_position = node.create_publisher(ForeLegPosition, leg_topic(segment, side, "position"), q)
        if self.has_fore:
            self.pub_contact = node.create_publisher(Contact, leg_topic(segment, side, "contact"), q_change)

        # subscriptions: exactly the neighbours (topics.graph_spec), plus the legs it
        # relays to around a planned absent neighbour (Source.FORE2 / REAR2)
        # (raw: the callbacks get the serialized bytes and decode only what they use)
        senders = join.senders
        plan = self.plan
        fore = (LegCommand, "command") if carried else (ForeLegPosition, "position")
        types = {Source.FORE: fore, Source.FORE2: fore,
                 Source.REAR: (Contact, "contact"), Source.REAR2: (Contact, "contact"),
                 Source.PARTNER: (InMode4, "in_mode_4")}
        subs: list = [node.create_subscription(LegState, leg_topic(segment, side, "state"), self._on_state, q,
                                               raw=True)]
        needed = [1]
        self.callbacks = {source: self._callback(source) for source in join.needs if source is not Source.STEERING}
        # the neighbour callbacks by their old names (tests feed the node through them)
        self._on_fore = self.callbacks.get(Source.FORE)
        self._on_rear = self.callbacks.get(Source.REAR)
        self._on_partner = self.callbacks.get(Source.PARTNER)
        for source in join.needs:
            if source is Source.STEERING:
                subs.append(node.create_subscription(SteeringCommand, STEERING, self._on_steering, q, raw=True))
                needed.append(0 if plan.outage("operator", 0) is not None else 1)
                continue
            msg_type, what = types[source]
            seg, sd = senders[source]
            subs.append(node.create_subscription(msg_type, leg_topic(seg, sd, what), self.callbacks[source],
                                                 q if msg_type in (ForeLegPosition, LegCommand) else q_change,
                                                 raw=True))
            lost = plan.leg_outage(seg, sd, 0)          # a leg out from the start has no publisher
            needed.append(0 if lost is not None and lost.for_good else 1)
        self.subscriptions = subs
        # the simulator, and the rear leg when it reads the position there
        command_readers = 1 + (self._readers_at_start("position") if carried and self.has_rear else 0)
        pubs = [(self.pub_command, command_readers), (self.pub_in_mode_4, self._readers_at_start("in_mode_4"))]
        if self.pub_position is not None:
            pubs.append((self.pub_position, self._readers_at_start("position")))
        if self.pub_contact is not None:
            pubs.append((self.pub_contact, self._readers_at_start("contact")))
        self.ready = ReadyReporter(node, pubs, list(zip(subs, needed)))
        self.reporter = RejectionReporter(node, self.rejections)
        # the launcher's notice of a neighbour that exited: stop waiting for it at once
        self.sub_faults = node.create_subscription(String, FAULTS, self._on_fault_notice, q)

        # one-shot deadline timer, armed only while the join waits for a neighbour
        self._deadline_timer = node.create_timer(self.deadline_s, self._on_deadline)
        self._deadline_timer.cancel()
        self._timer_armed = False
        self._names = {src: leg_name(*who) if who is not None else "operator" for src, who in senders.items()
                       if src in join.needs or src is Source.STEERING}

    def _readers_at_start(self, what: str) -> int:
        """1 if some leg reads this leg's ``what`` at tick 0 (its neighbour, or a leg that
        relays around a neighbour lost from the start), else 0 (ReadyReporter)."""
        plan, me, n = self.plan, (self.segment, self.side), self.segments

        def lost(leg) -> bool:
            o = plan.leg_outage(*leg, 0)
            return o is not None and o.for_good
        if what == "in_mode_4":
            readers = [(self.segment, self.side.other)]
        elif what == "position":
            readers = [(self.segment + 1, self.side)] + [
                r for r in leg_ids(n) if r[0] > 1 and plan.ever_absent(r[0] - 1, r[1]) and fore_relay(*r) == me]
        else:
            readers = [(self.segment - 1, self.side)] + [
                r for r in leg_ids(n) if r[0] < n and plan.ever_absent(r[0] + 1, r[1]) and rear_relay(*r, n) == me]
        return 1 if any(not lost(r) for r in readers) else 0

    @property
    def ticks_done(self) -> int:
        return self.join.ticks_done

    @property
    def late_neighbours(self) -> dict[str, int]:
        """Ticks answered with a neighbour's latest message instead of its missing one."""
        return self.join.late

    def _warn_refused(self, text: str) -> None:
        self.log.warning(text)
        self.reporter.poke()

    @property
    def rejected(self) -> dict[str, int]:
        """Refused messages by "what: reason" (core/validate.py)."""
        return dict(self.rejections.counts)

    # ------------------------------------------------------------------ callbacks
    # Every callback receives serialized bytes; what the join cannot use any more (older
    # than what the next tick needs) is dropped before it is decoded; the rest is decoded
    # and checked (core/validate.py) before the join sees it.
    def _callback(self, source: Source):
        sender = self.join.senders[source]
        if self.carried and source in (Source.FORE, Source.FORE2):
            # the fore leg's command: checked whole, its position offered (core/validate.py)
            lower, upper = self._lower, self._upper
            return lambda data: self._offer(
                source, data, cdr.decode_command_carrying,
                lambda m: validate.check_carried_position(*m, sender, lower, upper), pick=lambda m: m[1])
        decode, check = {
            Source.FORE: (cdr.decode_fore_position, validate.check_fore_position),
            Source.FORE2: (cdr.decode_fore_position, validate.check_fore_position),
            Source.REAR: (cdr.decode_contact, validate.check_contact),
            Source.REAR2: (cdr.decode_contact, validate.check_contact),
            Source.PARTNER: (cdr.decode_in_mode_4, validate.check_in_mode_4)}[source]
        return lambda data: self._offer(source, data, decode, lambda m: check(m, sender))

    def _on_state(self, data: bytes) -> None:
        self._offer(Source.STATE, data, cdr.decode_leg_state,
                    lambda s: validate.check_leg_state(s, *self._state_check))

    def _announce_of(self, source: Source, data: bytes):
        """A state's Announce (read only by a join on change)."""
        if source is Source.STATE and self.on_change:
            return cdr.decode_announce(data)
        return None

    def _on_steering(self, data: bytes) -> None:
        self._offer(Source.STEERING, data, cdr.decode_steering, validate.check_steering)

    def _offer(self, source: Source, data: bytes, decode, check, pick=None) -> None:
        """Decode, check and offer one message (``pick``: what of the decoded value the
        join gets, when it is not all of it)."""
        try:
            tick = cdr.tick_of(data)
        except _DECODE_ERRORS:
            self.rejections.refuse(source.label, "undecodable", time.monotonic())
            return
        join = self.join
        if not join.wants(source, tick):
            return
        what = source.label
        try:
            msg = decode(data)
        except _DECODE_ERRORS as exc:
            self.rejections.refuse(what, "undecodable", time.monotonic(), str(exc))
            return
        bad = check(msg) or validate.check_stamp(tick, cdr.stamp_ns(data), self._dt_ns)
        if bad is None and source is not Source.STATE:
            horizon = join.horizon
            if horizon is not None and tick > horizon + validate.FUTURE_TICKS:
                bad = "stamp from the future"
        now = time.monotonic()
        if bad is not None:
            self.rejections.refuse(what, bad, now, f"tick {tick}")
            return
        duplicates = join.duplicates
        before = duplicates.get(what, 0) if duplicates else 0
        ready = join.offer(source, tick, msg if pick is None else pick(msg), now=now,
                           announce=self._announce_of(source, data))
        if duplicates and duplicates.get(what, 0) != before:
            self.rejections.refuse(what, "duplicate", now, f"tick {tick}")
        if ready is not None:
            self._answer(ready)
        elif join.waiting and not self._timer_armed:
            self._deadline_timer.reset()
            self._timer_armed = True

    def _on_fault_notice(self, msg) -> None:
        """``{"node": "/fcp/leg_L4", "event": "exited"}``: that neighbour (or the operator)
        is silent from now on -- no deadline to wait for (core/tickjoin.py TickJoin.silence)."""
        try:
            info = json.loads(msg.data)
            node, event = str(info["node"]), str(info["event"])
        except (ValueError, KeyError, TypeError):
            self.rejections.refuse("fault notice", "not JSON with node and event", time.monotonic())
            return
        if event != "exited":
            return
        name = node.rsplit("/", 1)[-1]
        for source, who in self._names.items():
            if who == name and source in self.join.needs:
                ready = self.join.silence(source, time.monotonic())
                self.log.warning(f"{node} exited (the launcher says): not waiting for its {source.label} "
                                 "messages until it speaks again")
                if ready is not None:
                    self._answer(ready)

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
        state = ready.state
        if ready.rejoin == "rebuild":
            self.controller.rebuild(state, ready.inputs)
            self.log.info(f"tick {k}: joined late: automaton rebuilt from what it observes "
                          f"(mode {int(self.controller.mode)})")
        elif ready.rejoin == "resume":
            self.controller.on_rejoin()
            self.log.info(f"tick {k}: back after its outage, resuming in mode {int(self.controller.mode)}")
        command, out = self.controller.step(state, ready.inputs)
        # what goes out (a restarted leg sends everything once: its neighbours may hold
        # older content than its initial one)
        messages = self.outbox.after_tick(k, out, fresh=ready.rejoin == "rebuild")
        # the simulator's critical path first; the command says what this leg has published
        stamp, frame = k * self._dt_ns, self._frame
        self.pub_command.publish(cdr.encode_leg_command(command, stamp, frame, self.outbox.published,
                                                        out.fore_position))
        for what, msg in messages:
            if what == "position":
                self.pub_position.publish(cdr.encode_fore_position(msg, stamp, frame))
            elif what == "contact":
                self.pub_contact.publish(cdr.encode_contact(msg, stamp, frame))
            else:
                self.pub_in_mode_4.publish(cdr.encode_in_mode_4(msg, stamp, frame))

    def destroy(self) -> None:
        self.reporter.flush()
        self.node.destroy_node()


class RejectionReporter:
    """Publishes a node's refusal counts on /fcp/rejections (std_msgs/String, JSON
    ``{"node": ..., "rejected": {"what: reason": n}}``, transient local) when they change,
    at most every REJECTION_REPORT_PERIOD_S; the launcher adds the latest of each node to
    the summary.  The publisher is made at the first refusal (a run without bad input has
    no such endpoint); transient local, so the launcher gets the counts once it matches."""

    def __init__(self, node, rejections: validate.Rejections):
        self.node, self.rejections = node, rejections
        self._pub = None
        self._String = String
        self._msg = String()
        self._sent = 0
        self._timer = None

    def poke(self) -> None:
        """A refusal happened: report within REJECTION_REPORT_PERIOD_S (the timer is made
        at the first one)."""
        if self._timer is None:
            self._timer = self.node.create_timer(REJECTION_REPORT_PERIOD_S, self.flush)

    def flush(self) -> None:
        total = self.rejections.total
        if total == self._sent:
            return
        self._sent = total
        if self._pub is None:
            self._pub = self.node.create_publisher(self._String, REJECTIONS, latched_qos())
        self._msg.data = json.dumps({"node": self.node.get_fully_qualified_name(),
                                     "rejected": self.rejections.counts})
        try:
            self._pub.publish(self._msg)
        except Exception:       # shutting down
            pass


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description="One leg-controller node of the FCP graph.")
    parser.add_argument("legs", nargs="*", metavar="leg",
                        help="which leg(s), e.g. L3 or leg_R10 (sets name, segment, side); several: one node each")
    parser.add_argument("--scenario", default=None, metavar="FILE",
                        help="the run's scenario: its fault entries (planned outages, relays) apply")
    parser.add_argument("--spare", action="store_true",
                        help="a warm spare (fcp-launch starts one): start, initialise ROS with the given ROS "
                             "arguments, then wait on stdin for the line that says which leg(s) to become "
                             "and with which arguments (ros/spare.py)")
    return parser


def _scenario_of(args):
    """(scenario or None, problem or None) of the parsed arguments."""
    if args.scenario is None:
        return None, None
    try:
        return resolve_scenario(args.scenario), None
    except ScenarioError as exc:
        return None, str(exc)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    args = _parser().parse_args(own)
    if args.spare:
        if args.legs or args.scenario is not None:
            return fail(PROG, "--spare takes no legs and no --scenario: they come with the hand-over on stdin")
        return _spare(ros_args)
    scenario, problem = _scenario_of(args)
    if problem is not None:
        return fail(PROG, problem)
    die_with_parent()
    stop = StopFlag().install()
    try:
        context = init_context(["fcp-leg"] + ros_args)
    except Exception as exc:
        return fail(PROG, f"bad ROS arguments: {exc}")
    return _serve(args.legs or [None], scenario, context, stop)


def _serve(names: list[str | None], scenario, context, stop: StopFlag, placeholder=None) -> int:
    """Create the leg node(s) in ``context`` and spin until stopped (a fresh process and a
    warm spare after its hand-over alike); ``placeholder``: the spare's node that made its
    DDS participant, destroyed once the legs exist (they keep the participant)."""
    legs: list[LegNode] = []
    executor = None
    closers = [placeholder.destroy_node] if placeholder is not None else []
    try:
        try:
            for name in names:
                legs.append(LegNode(name, context=context, scenario=scenario))
        except (ParameterError, ConfigError, ScenarioError, ValueError) as exc:
            return fail(PROG, str(exc))
        while closers:
            closers.pop()()
        executor = make_executor(context)
        for leg in legs:
            executor.add_node(leg.node)
            leg.log.info(f"up: segment {leg.segment}, side {leg.side.value}; waiting for states")
        spin_until(executor, lambda: stop.stopped, context=context)
        for leg in legs:
            extra = f"; refused {leg.rejections.total} messages: {leg.rejected}" if leg.rejections.total else ""
            leg.log.info(f"stopping ({stop.reason}) after {leg.ticks_done} ticks{extra}")
    finally:
        shutdown(executor, closers + [leg.destroy for leg in legs], context)
    return 0


#: The message types of a leg node.
_LEG_TYPES = (LegState, LegCommand, ForeLegPosition, Contact, InMode4, SteeringCommand, String)


def prepare() -> None:
    """What a leg's start does without an rclpy context, done ahead (common.prepare_start)."""
    prepare_start(_LEG_TYPES)


def _spare(ros_args: list[str]) -> int:
    """``fcp-leg --spare``: the slow part of a start done ahead (this interpreter and its
    imports, the rclpy context with the run's ROS arguments, the message type support and
    the DDS participant -- rmw makes it with a context's first node, here a placeholder
    ``/fcp/spare_<pid>`` without endpoints of the graph -- discovered by the graph while it
    waits), then the hand-over line on stdin (ros/spare.py): its output goes to the leg's
    log and it becomes the leg(s) exactly as a fresh process of those arguments would.  The
    launcher decides which leg and when; the spare only refuses a hand-over whose ROS
    arguments are not those its context has."""
    die_with_parent()
    stop = StopFlag().install()
    pid = os.getpid()
    try:
        context = init_context(["fcp-leg"] + ros_args)
    except Exception as exc:
        return fail(PROG, f"bad ROS arguments: {exc}")
    prepare()
    placeholder = Node(f"spare_{pid}", namespace=NAMESPACE, context=context, start_parameter_services=False,
                       enable_rosout=False)
    since = time.monotonic()
    print(f"{PROG}: warm spare (pid {pid}) {READY_TEXT}", flush=True)
    try:
        line = LineReader(sys.stdin.fileno()).read(lambda: stop.stopped)
        handoff = decode_handoff(line) if line is not None else None
    except HandoffError as exc:
        shutdown(None, [placeholder.destroy_node], context)
        return fail(PROG, f"warm spare (pid {pid}): {exc}")
    if handoff is None:
        why = f"stopping ({stop.reason})" if stop.stopped else "stdin closed"
        print(f"{PROG}: warm spare (pid {pid}): {why} before a leg was handed over", flush=True)
        shutdown(None, [placeholder.destroy_node], context)
        return 0
    _append_output_to(handoff.log)
    own, leg_ros_args = split_ros_args(list(handoff.argv))
    args = _parser().parse_args(own)
    scenario, problem = _scenario_of(args)
    if problem is None and (args.spare or not args.legs):
        problem = "the hand-over must name the leg(s) to become, and not --spare"
    if problem is None and leg_ros_args != ros_args:
        problem = (f"the hand-over's ROS arguments {leg_ros_args} are not the spare's {ros_args}: "
                   "such a leg must be started afresh")
    if problem is not None:
        shutdown(None, [placeholder.destroy_node], context)
        return fail(PROG, f"warm spare (pid {pid}): {problem}")
    print(f"{PROG}: the warm spare (pid {pid}, waiting {time.monotonic() - since:.1f} s) becomes "
          f"{' '.join(args.legs)}: {' '.join(handoff.argv)}", flush=True)
    return _serve(args.legs, scenario, context, stop, placeholder=placeholder)


def _append_output_to(log: Path) -> None:
    """This process's stdout and stderr (rcutils logs to fd 2) appended to ``log``."""
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


if __name__ == "__main__":
    exit_process(main())   # no interpreter teardown (common.exit_process)
