"""The tick semantics every layout shares, and the ROS-free ``direct`` loop.

Tick k: the plant publishes the 2N leg states of tick k; every leg answers with its
command of tick k, computed from its own state of tick k and its neighbours' messages of
tick k-1 only; then the plant advances one control period.  Tick 0 reads the messages of
"tick -1", the initial state of section VI.A (controller.initial_outputs).  The first
legs also read the operator's steering *for* tick k: the operator depends on nothing
but the clock and the teleop input, so there is no cycle; a command scheduled at tick k
holds from tick k.

:class:`DirectLoop` runs that with plain objects in one process; the ROS layouts run it
over topics (fcp_gait_ros/ros) and must give bit-identical trajectories.  Both decide what
a leg computes a tick from with the same :class:`~fcp_gait_ros.core.tickjoin.TickJoin`
per leg.  With a :class:`~fcp_gait_ros.core.faults.FaultPlan` the loop injects its faults
as the processes layout sees them: a killed leg is a fresh controller and join from the
tick it dies (a restarted process), a stopped one keeps its own; while a leg is out it
computes nothing, and the plant gets the command the simulator makes for it
(:func:`~fcp_gait_ros.core.faults.held_command`); while the operator is out no steering
goes out.  Without a plan, a leg's messages go through its
:class:`~fcp_gait_ros.core.tickjoin.Outbox` and every join reads what the simulator would
announce (``sim.lockstep_messages``: on change or every tick; core/tickjoin.py).  No rclpy
or pybullet here.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

from fcp_gait_ros.core.controller import LegController, LegOutputs, initial_outputs
from fcp_gait_ros.core.faults import FaultLog, FaultPlan, fore_relay, held_command, rear_relay
from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.messages import Command, LegCommand, LegState
from fcp_gait_ros.core.operator_logic import Operator, Rejected
from fcp_gait_ros.core.tickjoin import Outbox, Published, Source, TickJoin, announce_for

__all__ = ["leg_ids", "leg_index", "Plant", "TickObserver", "schedule_ticks", "DirectLoop", "lockstep_messages",
           "on_change", "position_in_command"]


def leg_ids(segments: int) -> list[tuple[int, Side]]:
    """Leg order used everywhere: [(1, L), (1, R), (2, L), (2, R), ..., (N, R)]."""
    return [(i, side) for i in range(1, segments + 1) for side in (Side.LEFT, Side.RIGHT)]


def leg_index(segment: int, side: Side) -> int:
    return 2 * (segment - 1) + side.index


def _receivers(segment: int, side: Side, segments: int, joins=None) -> list[tuple[int, str, Source]]:
    """Where the messages of leg (segment, side) go: (receiving leg's index, field of
    LegOutputs, the source as the receiver sees it) -- the fore_position to the rear leg,
    the contact to the fore leg, in_mode_4 to the coupled leg (docs/graph.md); with the
    ``joins``, also to a leg that relays around an absent one (Source.FORE2, REAR2)."""
    out = []
    if segment < segments:
        out.append((leg_index(segment + 1, side), "fore_position", Source.FORE))
    if segment > 1:
        out.append((leg_index(segment - 1, side), "contact", Source.REAR))
    out.append((leg_index(segment, side.other), "in_mode_4", Source.PARTNER))
    if joins is not None:
        for r, (seg, sd) in enumerate(leg_ids(segments)):
            needs = joins[r].needs
            if Source.FORE2 in needs and fore_relay(seg, sd) == (segment, side):
                out.append((r, "fore_position", Source.FORE2))
            if Source.REAR2 in needs and rear_relay(seg, sd, segments) == (segment, side):
                out.append((r, "contact", Source.REAR2))
    return out


def on_change(cfg, plan: FaultPlan | None = None) -> bool:
    """Whether a run publishes Contact and In-Mode-4 on change: ``sim.lockstep_messages``
    says on_change and there is no fault plan (a plan's faults are defined on every-tick
    streams; core/tickjoin.py)."""
    return cfg.sim.lockstep_messages == "on_change" and not plan


def position_in_command(cfg) -> bool:
    """Whether a leg's ForeLegPosition rides in its LegCommand (``sim.fore_position:
    in_command``; core/tickjoin.py Outbox), with or without a fault plan: a plan's faults
    on ``position`` apply to that stream as its rear leg reads it (core/tickjoin.py)."""
    return cfg.sim.fore_position == "in_command"


def lockstep_messages(segments: int, ticks: int, sent: dict[str, int]) -> dict:
    """Messages per tick of the lockstep: the 2N states, 2N commands, /clock and the
    steering of every tick, and the neighbour messages ``sent`` counts (position, contact,
    in_mode_4) over ``ticks``; against the 10N - 2 of publishing every message every tick."""
    legs = 2 * segments
    total = {"state": legs * ticks, "command": legs * ticks, "clock": ticks, "steering": ticks,
             "position": sent.get("position", 0), "contact": sent.get("contact", 0),
             "in_mode_4": sent.get("in_mode_4", 0)}
    every_tick = 10 * segments - 2
    per_tick = sum(total.values()) / ticks if ticks else 0.0
    return {"per_tick": round(per_tick, 3), "every_tick_protocol": every_tick,
            "ratio": round(per_tick / every_tick, 4) if ticks else None,
            "by_kind_per_tick": {k: round(v / ticks, 3) for k, v in total.items()} if ticks else {}}


class Plant(Protocol):
    """What the loop needs of a body: the kinematic harness or the PyBullet simulation."""

    def leg_states(self, tick: int) -> list[LegState]: ...
    def apply_commands(self, commands: Sequence[LegCommand]) -> None: ...
    def step_tick(self) -> None: ...


TickObserver = Callable[[int, Sequence[LegState], Sequence[LegCommand]], None]


def schedule_ticks(commands: Iterable[tuple[float, Command]], control_dt: float) -> list[tuple[int, Command]]:
    """(time [s], command) pairs to (tick, command), in order."""
    return [(int(round(t / control_dt)), c) for t, c in commands]


def _lacking(k: int, state, join) -> None:
    """A tick the direct loop cannot join is a bug: name the inputs that are missing."""
    raise RuntimeError(f"tick {k}: leg {state.side.value}{state.segment} lacks {[s.label for s in join.missing()]}")


@dataclass
class DirectLoop:
    """All 2N controllers and the operator called directly, with the lockstep semantics.

    Every leg's inputs come out of its :class:`TickJoin`, as in a leg node.  A leg's
    messages of tick k are offered to its neighbours' joins as soon as it has computed
    tick k, so the legs after it meet a neighbour a tick ahead -- which the join's
    buffering by tick stamp makes irrelevant.
    """
    cfg: object
    plant: Plant
    schedule: list[tuple[int, Command]]
    observers: list[TickObserver]
    plan: FaultPlan | None = None

    def __post_init__(self):
        n = self.cfg.robot.segments
        plan = self.plan if self.plan else None
        self.plan = plan
        self.controllers = [LegController(self.cfg, i, s) for i, s in leg_ids(n)]
        self.on_change = on_change(self.cfg, plan)
        self.joins = [TickJoin(self.cfg, i, s, plan=plan, announced=self.on_change) for i, s in leg_ids(n)]
        carried = position_in_command(self.cfg)
        self.outboxes = [Outbox(self.cfg, i, s, every_tick=not self.on_change, position_in_command=carried)
                         for i, s in leg_ids(n)]
        self.sent = {"position": 0, "contact": 0, "in_mode_4": 0}     # neighbour messages (planned runs)
        #: every leg's messages of the last tick computed ("tick -1" before the first)
        self.previous: list[LegOutputs] = [initial_outputs(self.cfg, i, s) for i, s in leg_ids(n)]
        self._make_routes()
        self.operator = Operator(self.cfg)
        self._pending = list(self.schedule)
        self.tick = 0
        self.faults = FaultLog(plan if plan is not None else FaultPlan(), self.cfg.sim.control_dt_s)
        if plan is not None:
            ids = leg_ids(n)
            self._outages = [plan.outages_of(leg_name(i, s)) for i, s in ids]
            self._kills = {o.start: [] for outs in self._outages for o in outs if o.kind == "kill"}
            for j, outs in enumerate(self._outages):
                for o in outs:
                    if o.kind == "kill":
                        self._kills[o.start].append(j)
            self._last: list[LegCommand | None] = [None] * len(ids)

    def _make_routes(self) -> None:
        n = self.cfg.robot.segments
        joins = self.joins if self.plan is not None else None
        self._routes = [[(self.joins[j].offer, field, source) for j, field, source in _receivers(i, s, n, joins)]
                        for i, s in leg_ids(n)]
        #: what -> [(offer, source)] of each leg (the Outbox's kinds; position, contact, in_mode_4)
        kind = {"fore_position": "position", "contact": "contact", "in_mode_4": "in_mode_4"}
        self._routes_by_kind = []
        for routes in self._routes:
            by: dict[str, list] = {"position": [], "contact": [], "in_mode_4": []}
            for offer, field, source in routes:
                by[kind[field]].append((offer, source))
            self._routes_by_kind.append(by)
        self._steered = [self.joins[leg_index(1, s)].offer for s in (Side.LEFT, Side.RIGHT)]

    def _apply_schedule(self, tick: int) -> None:
        while self._pending and self._pending[0][0] <= tick:
            try:
                self.operator.apply(self._pending.pop(0)[1])    # a Command or a TwistInput
            except Rejected:
                pass                    # refused, as the operator node refuses it: the last command stays

    def step(self) -> list[LegCommand]:
        """Run tick k; returns the commands of tick k."""
        if self.plan is not None:
            return self._step_planned()
        k = self.tick
        self._apply_schedule(k)
        steering = self.operator.steering(k)
        for offer in self._steered:
            offer(Source.STEERING, k, steering)
        states = self.plant.leg_states(k)
        commands, outputs = [], []
        n = self.cfg.robot.segments
        published = [o.published for o in self.outboxes]          # what the commands of k-1 said
        announce = None

        def of(segment: int, side: Side) -> Published:
            return published[leg_index(segment, side)]
        for controller, join, outbox, routes, state in zip(self.controllers, self.joins, self.outboxes,
                                                           self._routes_by_kind, states):
            if self.on_change:
                announce = announce_for(state.segment, state.side, n, of)
            ready = join.offer(Source.STATE, k, state, announce=announce)
            if ready is None:       # cannot happen: every message tick k reads was offered
                _lacking(k, state, join)
            command, out = controller.step(ready.state, ready.inputs)
            for what, msg in outbox.after_tick(k, out):
                for offer, source in routes[what]:
                    offer(source, k, msg)
            carried = outbox.carried(out)
            if carried is not None:                 # in the command: the rear leg reads it there
                for offer, source in routes["position"]:
                    offer(source, k, carried)
            commands.append(command)
            outputs.append(out)
        return self._finish_tick(k, states, commands, outputs)

    def _step_planned(self) -> list[LegCommand]:
        """Tick k with the plan's faults (module docstring)."""
        k, plan, cfg = self.tick, self.plan, self.cfg
        for j in self._kills.get(k, ()):              # the process dies: a fresh one rejoins later
            seg, side = leg_ids(cfg.robot.segments)[j]
            self.controllers[j] = LegController(cfg, seg, side)
            self.joins[j] = TickJoin(cfg, seg, side, plan=plan)
            self._make_routes()
        self._apply_schedule(k)
        if plan.outage("operator", k) is None:
            steering = self.operator.steering(k)
            for offer in self._steered:
                offer(Source.STEERING, k, steering)
        states = self.plant.leg_states(k)
        commands, outputs = [], list(self.previous)
        for j, (controller, join, routes, state) in enumerate(zip(self.controllers, self.joins, self._routes,
                                                                   states)):
            out_now = next((o for o in self._outages[j] if o.covers(k)), None)
            if out_now is not None:
                join.offer(Source.STATE, k, state)    # dropped by the plan (a restarted node sees them)
                command = held_command(cfg, state.segment, state.side, k, self._last[j], out_now.for_good)
                self.faults.held(leg_name(state.segment, state.side), out_now)
                commands.append(command)
                continue
            ready = join.offer(Source.STATE, k, state)
            if ready is None:
                _lacking(k, state, join)
            if ready.rejoin == "rebuild":
                controller.rebuild(ready.state, ready.inputs)
            elif ready.rejoin == "resume":
                controller.on_rejoin()
            command, out = controller.step(ready.state, ready.inputs)
            for offer, field, source in routes:
                offer(source, k, getattr(out, field))
            sent = self.sent
            sent["in_mode_4"] += 1
            if state.segment < cfg.robot.segments and not self.outboxes[j].position_in_command:
                sent["position"] += 1
            if state.segment > 1:
                sent["contact"] += 1
            self._last[j] = command
            commands.append(command)
            outputs[j] = out
        return self._finish_tick(k, states, commands, outputs)

    def _finish_tick(self, k: int, states, commands: list[LegCommand], outputs) -> list[LegCommand]:
        """The end of tick k in both paths: observers, the plant's step, the outputs kept."""
        for observe in self.observers:
            observe(k, states, commands)
        self.plant.apply_commands(commands)
        self.plant.step_tick()
        self.previous = outputs
        self.tick = k + 1
        return commands

    def lockstep_messages(self) -> dict:
        """Messages per tick so far, as the node graph sends them (:func:`lockstep_messages`)."""
        sent = dict(self.sent)
        for o in self.outboxes:
            for what, count in o.sent.items():
                sent[what] += count
        return lockstep_messages(self.cfg.robot.segments, self.tick, sent)

    def run(self, ticks: int, progress: Callable[[int], None] | None = None) -> None:
        for _ in range(ticks):
            self.step()
            if progress is not None:
                progress(self.tick)
