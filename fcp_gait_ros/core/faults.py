"""The fault plan of a run: which node is out at which tick, and which topic is faulty.

A scenario's ``faults`` entries (core/scenario.py :class:`FaultEntry`) and ``fcp-launch
--disable-leg`` become one :class:`FaultPlan` in ticks, which every layout reads the same
way, so a faulted run is as reproducible as any other (docs/graph.md, "Failure model"):

* an :class:`Outage` of a node: from tick ``start`` it computes nothing and sends
  nothing; at tick ``end`` it computes again (``None``: lost for good).  ``kill`` with
  respawn: a restarted node that rebuilds its automaton from what it observes at
  ``end``; ``stop``: the same process, resumed with the state it had; ``lost``: gone for
  good (``respawn: false``, ``--disable-leg``).  A leg that is out is held by the
  simulator (stance hold, or lifted clear of the ground when lost for good), and its
  neighbours do not wait for it: leg i's messages stamped s are absent exactly when
  ``start <= s < end``;
* a :class:`TopicFault`: the receivers of ``topic`` drop its messages stamped in
  [start, end) (using the latest one before), or see them ``delay`` ticks late.

Relaying around an absent leg (:func:`fore_relay`, :func:`rear_relay`): the rear leg
reads the position of the nearest leg in front of the absent one -- two segments ahead,
or, behind an absent first leg, the other first leg (mirrored) --, the fore leg reads the
contact of the leg behind the absent one (none behind an absent end leg: the fore leg
then leaves at the End line), and the coupled leg does not wait for it.

Pure module: no rclpy, no pybullet.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.errors import ScenarioError
from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.messages import LegCommand

__all__ = ["Outage", "TopicFault", "FaultPlan", "fore_relay", "rear_relay", "leg_of_node",
           "TOPIC_FAULT_TOPICS", "EMPTY_PLAN", "HELD_MODE", "held_command", "FaultLog"]

#: The ``mode`` of a command the simulator makes for a leg that is out (no automaton).
HELD_MODE = 0
#: A killed node rejoins at least this many ticks after its fault's t.
MIN_REJOIN_TICKS = 10

#: What a topic fault may name: the neighbour messages, the commands and the steering.
TOPIC_FAULT_TOPICS = ("position", "contact", "in_mode_4", "command")
STEERING_TOPIC = "/fcp/steering"

Leg = tuple[int, Side]


def leg_of_node(node: str) -> Leg | None:
    """``L5`` / ``leg_L5`` -> (5, Side.LEFT); anything else (``operator``) -> None."""
    name = node[4:] if node.startswith("leg_") else node
    if len(name) >= 2 and name[0] in ("L", "R") and name[1:].isdigit():
        return int(name[1:]), Side(name[0])
    return None


def fore_relay(segment: int, side: Side) -> Leg | None:
    """Whose position leg (segment, side) reads when its fore leg is absent: two segments
    ahead on its own side, or -- behind an absent first leg -- the other first leg."""
    if segment >= 3:
        return segment - 2, side
    if segment == 2:
        return 1, side.other
    return None


def rear_relay(segment: int, side: Side, segments: int) -> Leg | None:
    """Whose contact leg (segment, side) reads when its rear leg is absent (None: no leg
    behind the absent one; the leg then leaves stance at the End line)."""
    return (segment + 2, side) if segment + 2 <= segments else None


@dataclass(frozen=True)
class Outage:
    """A node out of the lockstep for ticks [start, end) (end None: for good)."""
    node: str                 # "leg_L5", "operator", "recorder"
    kind: str                 # "kill" (respawned), "stop", "lost"
    start: int
    end: int | None
    origin: str = ""          # "faults[2]" or "--disable-leg"

    @property
    def leg(self) -> Leg | None:
        return leg_of_node(self.node)

    def covers(self, tick: int) -> bool:
        return self.start <= tick and (self.end is None or tick < self.end)

    @property
    def for_good(self) -> bool:
        return self.end is None


@dataclass(frozen=True)
class TopicFault:
    """The receivers of ``topic`` miss (drop) or see late (delay) its messages stamped in
    [start, end)."""
    topic: str
    kind: str                 # "drop" | "delay"
    start: int
    end: int
    delay: int = 0            # ticks (delay)
    origin: str = ""

    def covers(self, stamp: int) -> bool:
        return self.start <= stamp < self.end


@dataclass(frozen=True)
class FaultPlan:
    """Every outage and topic fault of a run, in ticks (see the module docstring)."""
    outages: tuple[Outage, ...] = ()
    topic_faults: tuple[TopicFault, ...] = ()
    _by_node: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        by_node: dict[str, list[Outage]] = {}
        for o in self.outages:
            by_node.setdefault(o.node, []).append(o)
        object.__setattr__(self, "_by_node", {k: tuple(sorted(v, key=lambda o: o.start))
                                              for k, v in by_node.items()})

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, cfg, scenario, disabled: tuple[str, ...] | list[str] = ()) -> FaultPlan:
        """The plan of ``scenario``'s fault entries (ticks of cfg.sim.control_dt_s) and of
        the legs in ``disabled`` (lost from tick 0).  A leg beyond robot.segments, a topic
        that is not a fault topic, or two outages of one node that overlap raise a
        ScenarioError naming the entry."""
        dt = cfg.sim.control_dt_s
        n = cfg.robot.segments
        source = str(getattr(scenario, "source", "<scenario>"))
        outages: list[Outage] = []
        topics: list[TopicFault] = []

        def tick(t: float) -> int:
            return int(round(t / dt))

        def check_leg(node: str, key: str) -> str:
            leg = leg_of_node(node)
            if leg is None:
                return node
            if not 1 <= leg[0] <= n:
                raise ScenarioError(source, key, f"leg {node} does not exist: robot.segments is {n}")
            return leg_name(*leg)

        for name in disabled:
            leg = leg_of_node(name)
            if leg is None:
                raise ScenarioError("--disable-leg", "", f"not a leg name: {name!r} (expected e.g. L5)")
            outages.append(Outage(check_leg(name, "--disable-leg"), "lost", 0, None, "--disable-leg"))
        for i, f in enumerate(scenario.faults):
            key = f"faults[{i}]"
            a = tick(f.t)
            if f.fault == "kill":
                node = check_leg(f.node, f"{key}.node")
                end = a + tick(f.rejoin_after) if f.respawns else None
                if end is not None and node != "recorder" and end - a < MIN_REJOIN_TICKS:
                    raise ScenarioError(source, f"{key}.rejoin_after_s",
                                        f"must be at least {MIN_REJOIN_TICKS * dt:g} s ({MIN_REJOIN_TICKS} ticks: "
                                        f"the node is killed a tick after t and must be restarted), "
                                        f"got {f.rejoin_after:g}")
                if node == "recorder":
                    end = a                    # the recorder does not take part in the lockstep
                outages.append(Outage(node, "kill" if f.respawns else "lost", a, end, key))
            elif f.fault == "stop":
                node = check_leg(f.node, f"{key}.node")
                outages.append(Outage(node, "stop", a, a + max(1, tick(f.duration_s)), key))
            else:
                topic = f.topic.strip()
                if not _is_fault_topic(topic, n):
                    raise ScenarioError(source, f"{key}.topic",
                                        f"not a topic a fault can be injected on: {topic!r} (expected "
                                        f"{STEERING_TOPIC} or /fcp/leg_<L|R><1..{n}>/"
                                        f"<{'|'.join(TOPIC_FAULT_TOPICS)}>)")
                delay = max(1, tick(f.delay_s)) if f.fault == "delay" else 0
                topics.append(TopicFault(topic, f.fault, a, a + max(1, tick(f.duration_s)), delay, key))
        plan = cls(tuple(outages), tuple(topics))
        for node, spans in plan._by_node.items():
            for first, second in zip(spans, spans[1:]):
                if first.end is None or second.start < first.end:
                    raise ScenarioError(source, second.origin,
                                        f"{node} is already out at t={second.start * dt:g} s ({first.origin})")
        return plan

    # ------------------------------------------------------------------ queries
    def __bool__(self) -> bool:
        return bool(self.outages or self.topic_faults)

    def outage(self, node: str, tick: int) -> Outage | None:
        """The outage of ``node`` ("leg_L5", "operator") covering ``tick``, if any."""
        for o in self._by_node.get(node, ()):
            if o.covers(tick):
                return o
        return None

    def outages_of(self, node: str) -> tuple[Outage, ...]:
        return self._by_node.get(node, ())

    def leg_outage(self, segment: int, side: Side, tick: int) -> Outage | None:
        return self.outage(leg_name(segment, side), tick)

    def absent(self, segment: int, side: Side, stamp: int) -> bool:
        """Whether leg (segment, side) sends no message stamped ``stamp``."""
        return self.leg_outage(segment, side, stamp) is not None

    def ever_absent(self, segment: int, side: Side) -> bool:
        return leg_name(segment, side) in self._by_node

    def lost_legs(self, tick: int) -> list[Leg]:
        """Legs lost for good at ``tick``."""
        return [o.leg for o in self.outages if o.leg is not None and o.for_good and o.covers(tick)]

    def topic_fault(self, topic: str, stamp: int) -> TopicFault | None:
        for f in self.topic_faults:
            if f.topic == topic and f.covers(stamp):
                return f
        return None

    def faulty_topics(self) -> set[str]:
        return {f.topic for f in self.topic_faults}

    # ------------------------------------------------------------------ as text (command lines)
    def to_json(self) -> str:
        return json.dumps({"outages": [[o.node, o.kind, o.start, o.end, o.origin] for o in self.outages],
                           "topics": [[f.topic, f.kind, f.start, f.end, f.delay, f.origin]
                                      for f in self.topic_faults]}, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> FaultPlan:
        data = json.loads(text)
        return cls(tuple(Outage(*row) for row in data.get("outages", ())),
                   tuple(TopicFault(*row) for row in data.get("topics", ())))

    def describe(self, dt: float) -> list[str]:
        """One line per fault, for logs: ``leg_L5: kill at t=10.00 s, rejoins at t=10.50 s``."""
        out = []
        for o in self.outages:
            until = "for good" if o.end is None else f"back at t={o.end * dt:.2f} s"
            out.append(f"{o.node}: {o.kind} at t={o.start * dt:.2f} s, {until} ({o.origin})")
        for f in self.topic_faults:
            extra = f" by {f.delay * dt:g} s" if f.kind == "delay" else ""
            out.append(f"{f.topic}: {f.kind}{extra} for stamps t={f.start * dt:.2f}..{f.end * dt:.2f} s "
                       f"({f.origin})")
        return out


EMPTY_PLAN = FaultPlan()


def _is_fault_topic(topic: str, segments: int) -> bool:
    if topic == STEERING_TOPIC:
        return True
    parts = topic.split("/")
    if len(parts) != 4 or parts[0] != "" or parts[1] != "fcp" or not parts[2].startswith("leg_"):
        return False
    leg = leg_of_node(parts[2])
    return leg is not None and 1 <= leg[0] <= segments and parts[3] in TOPIC_FAULT_TOPICS


# --------------------------------------------------------------------------- what the body does

def held_command(cfg, segment: int, side: Side, tick: int, last: LegCommand | None,
                 for_good: bool) -> LegCommand:
    """The command the simulator applies for a leg that is out at ``tick``: its joints
    held where its last command put them (stance hold; before any command, the initial
    stance of VI.A), or, lost for good, lifted clear of the ground (:func:`lifted_tip`).
    Mode HELD_MODE.  Every layout makes the same one (sim node and direct loop)."""
    if for_good or last is None:
        tip = lifted_tip(cfg, segment, side) if for_good else modes.initial_tip(cfg.gait)
        angles = np.array(kinematics.inverse(kinematics.LegGeometry.from_robot(cfg.robot), tip, side).angles)
    else:
        angles, tip = np.array(last.desired_joint_angles, dtype=float), np.array(last.desired_tip_position)
    return LegCommand(tick=tick, segment=segment, side=side, desired_joint_angles=angles,
                      desired_tip_position=np.array(tip, dtype=float), mode=HELD_MODE, ik_clamped=False)


#: A leg lost for good is held this far above the ground of a level trunk [m] (lifted_tip).
LOST_LEG_CLEARANCE_M = 0.06


def lifted_tip(cfg, segment: int, side: Side) -> np.ndarray:
    """Where a leg lost for good is held (ours; docs/paper-notes.md, "Lost legs"): under
    its mounting point, at P_target's y, LOST_LEG_CLEARANCE_M above the ground of a level
    trunk -- clear of the ground while the trunk is carried level, and an outrigger that
    catches it when it rolls or sags toward the missing leg.  Held out at P_up instead, a
    lost leg let its trunk roll toward it (the other side's legs then lost their reach: a
    right leg hovering for seconds in mode 3 with L4 lost) and a lost first leg let the
    head sag to the ground whenever the other first leg swung; forward speed after the
    loss at 5 s, one 30 s run each: L4 0.41 / R1 0.48 of the unfaulted run's at P_up,
    0.79 / 0.66 held low."""
    gait = cfg.gait
    return np.array([0.0, gait.target_y_m, gait.control_area.lz_m / 2.0 - LOST_LEG_CLEARANCE_M])


class FaultLog:
    """What happened to each fault of a run, for the summary's ``faults``: per node
    fault, the tick it failed, the tick it rejoined, the ticks it missed and the commands
    the simulator held for it; per topic fault, its window.  Planned faults come from the
    plan (the same in every layout); ``unplanned`` ones are what the simulator saw."""

    def __init__(self, plan: FaultPlan, control_dt_s: float):
        self.plan, self.dt = plan, control_dt_s
        self._held: dict[tuple[str, str], int] = {}
        self._unplanned: list[dict] = []
        self._open: dict[str, dict] = {}

    def held(self, node: str, outage: Outage) -> None:
        key = (node, outage.origin)
        self._held[key] = self._held.get(key, 0) + 1

    def unplanned_out(self, node: str, tick: int, what: str) -> None:
        """``node`` stopped answering at ``tick`` (a deadline missed, a death seen)."""
        if node in self._open:
            return
        rec = {"node": node, "fault": what, "origin": "unplanned", "planned": False,
               "tick_failed": tick, "t_failed_s": round(tick * self.dt, 3), "tick_rejoined": None,
               "t_rejoined_s": None, "missed_ticks": 0, "commands_held": 0}
        self._open[node] = rec
        self._unplanned.append(rec)

    def unplanned_held(self, node: str) -> None:
        rec = self._open.get(node)
        if rec is not None:
            rec["commands_held"] += 1
            rec["missed_ticks"] += 1

    def unplanned_back(self, node: str, tick: int) -> None:
        rec = self._open.pop(node, None)
        if rec is not None:
            rec["tick_rejoined"], rec["t_rejoined_s"] = tick, round(tick * self.dt, 3)

    def summary(self, ticks_run: int) -> list[dict]:
        out = []
        for o in self.plan.outages:
            if o.start >= ticks_run and o.start > 0:
                continue                                   # after the end of the run
            back = o.end if o.end is not None and o.end <= ticks_run else None
            missed = (back if back is not None else ticks_run) - o.start
            out.append({"node": o.node, "fault": o.kind, "origin": o.origin, "planned": True,
                        "tick_failed": o.start, "t_failed_s": round(o.start * self.dt, 3),
                        "tick_rejoined": back, "t_rejoined_s": None if back is None else round(back * self.dt, 3),
                        "missed_ticks": max(0, missed),
                        "commands_held": self._held.get((o.node, o.origin), 0) if o.leg is not None else None})
        for f in self.plan.topic_faults:
            if f.start >= ticks_run:
                continue
            out.append({"topic": f.topic, "fault": f.kind, "origin": f.origin, "planned": True,
                        "tick_from": f.start, "tick_to": min(f.end, ticks_run),
                        "delay_ticks": f.delay if f.kind == "delay" else None})
        return out + [dict(r) for r in self._unplanned]
