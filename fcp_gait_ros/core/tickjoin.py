"""The tick join: which messages one leg computes tick k from (the lockstep rule).

A leg computes tick k when it holds

* its own ``LegState`` of tick k,
* its neighbours' messages stamped k-1 -- the fore leg's position (segment > 1), the rear
  leg's Contact (segment < N), the coupled leg's In-Mode-4 -- where tick 0 reads the
  "tick -1" messages of :func:`~fcp_gait_ros.core.controller.initial_outputs` (no wait),
* for the first legs, the operator's steering stamped k.

:class:`TickJoin` buffers what it is offered by tick stamp, so the answer does not depend
on arrival order (a neighbour may run a tick ahead: its message for tick k+1 waits in the
buffer); it drops what no later tick can use (:meth:`TickJoin.wants` tells a caller so
before it decodes anything); a state older than one already answered is ignored, and of
several unanswered states the newest is answered.  A neighbour message still missing
``sim.neighbour_deadline_s`` after the state began to wait is replaced by the latest one
received from that neighbour -- counted per neighbour in :attr:`TickJoin.late` -- when the
caller says the deadline may have passed (:meth:`TickJoin.expire`).

Faults (docs/graph.md, "Failure model").  A neighbour whose message was replaced at the
deadline is *silent*: later ticks no longer wait for it (its latest message stands in,
counted in ``late``) until a message of it that a later tick can use arrives -- a dead
neighbour stalls the leg once, not every tick.  A second message of one source and
tick is a duplicate: the first one is kept (counted in :attr:`TickJoin.duplicates`).
With a :class:`~fcp_gait_ros.core.faults.FaultPlan` the join knows in advance which
neighbour sends nothing for which stamps and never waits for it: the rear leg of an
absent leg reads the position of the leg in front of it instead (Source.FORE2), the
fore leg the contact of the leg behind it (Source.REAR2), the coupled leg gets None,
a first leg the operator's latest steering; a dropped topic gives the latest message
before the window, a delayed one the message stamped ``delay`` ticks earlier.  The
leg's own outages are skipped (no state in one is answered); the first tick answered
after one says so (``ReadyTick.rejoin``: "rebuild" for a fresh join -- a restarted
process --, "resume" for one that was stopped).

Messages on change (``sim.lockstep_messages: on_change``, docs/graph.md "Messages on
change").  Contact and In-Mode-4 change only at landings and mode changes, so a leg
publishes them only when their content changes (:class:`Outbox`; the fore position,
which changes every tick, every tick, in the leg's LegCommand with ``sim.fore_position:
in_command``).  Each LegCommand of tick k carries the stamps of
its leg's latest Contact and In-Mode-4 (:class:`Published`); the simulator relays them in
the neighbours' LegStates of tick k+1 (:class:`Announce`, :func:`announce_for`), and a join
built with ``announced=True`` reads the rear Contact and the partner's In-Mode-4 of exactly
the announced stamp -- the sender's content after tick k-1, bit for bit what publishing
every tick gives -- and waits for nothing else of theirs.  A message older than the one
last read is stale; one of the announced stamp that does not come is replaced at the
deadline like any missing message (the neighbour is silent from then on).  A restarted
sender publishes everything after its first tick (its new stamps are later than any of
its old ones); a restarted receiver gets its neighbours' latest Contact and In-Mode-4
from the publishers' history (transient-local QoS, ros/topics.py).  A run with a fault
plan publishes every message every tick (the plan's relays, drops and delays are defined
on every-tick streams).

The class never reads a clock: the caller passes its own time (``now`` [s], any
monotonic clock; only differences count).  The leg node passes wall time; the direct loop
never waits, so time does not matter there.  Both layouts use this one class
(ros/leg_node.py, core/lockstep.py ``DirectLoop``).  No rclpy or pybullet here.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from fcp_gait_ros.core.automaton import NeighbourInputs
from fcp_gait_ros.core.controller import initial_outputs
from fcp_gait_ros.core.faults import FaultPlan, fore_relay, rear_relay
from fcp_gait_ros.core.frames import Side, leg_name

__all__ = ["Source", "ReadyTick", "TickJoin", "DEADLINE_TOLERANCE", "Announce", "Published", "announce_for",
           "Outbox", "ANNOUNCED"]

#: A wait counts as expired at this fraction of the deadline: a one-shot timer of exactly
#: the deadline may fire a hair early.
DEADLINE_TOLERANCE = 0.999


@dataclass(frozen=True, slots=True)
class Announce:
    """What a leg's LegState of tick k says about its neighbours' messages on change: the
    stamps of the rear leg's latest Contact and of the partner's latest In-Mode-4 after
    tick k-1 (relayed by the simulator from their LegCommands; -1: the initial message)."""
    rear_contact_tick: int = -1
    partner_in_mode_4_tick: int = -1


@dataclass(frozen=True, slots=True)
class Published:
    """What a leg's LegCommand of tick k says about its own messages: the stamps of its
    latest Contact and In-Mode-4 (-1: none sent yet, the initial ones stand)."""
    contact_tick: int = -1
    in_mode_4_tick: int = -1


def announce_for(segment: int, side: Side, segments: int, published) -> Announce:
    """The Announce of leg (segment, side) from every leg's :class:`Published` of the tick
    before (``published(segment, side)`` -> Published); what the simulator relays."""
    return Announce(rear_contact_tick=published(segment + 1, side).contact_tick if segment < segments else -1,
                    partner_in_mode_4_tick=published(segment, side.other).in_mode_4_tick)


class Source(IntEnum):
    """Where a message comes from, as seen by the receiving leg.  (An IntEnum: it keys
    the join's buffers, and an Enum's hash is a Python call, an int's is not.)"""
    FORE = 0                 # ForeLegPosition of leg i-1
    REAR = 1                 # Contact of leg i+1
    PARTNER = 2              # InMode4 of the coupled leg
    STEERING = 3             # SteeringCommand of the operator (first legs)
    STATE = 4                # its own LegState (simulator)
    FORE2 = 5                # ForeLegPosition relayed around an absent fore leg (faults.fore_relay)
    REAR2 = 6                # Contact relayed around an absent rear leg (faults.rear_relay)

    @property
    def label(self) -> str:
        """"fore", "rear", "partner", "steering" or "state" (logs, :attr:`TickJoin.late`)."""
        return _LABEL[self]

    @property
    def field(self) -> int:
        """The NeighbourInputs field a message of this source fills (FORE2 the fore, ...)."""
        return _FIELD[self]


_LABEL = {s: s.name.lower() for s in Source}       # looked up per message (an Enum's name is slow)
#: The sources a join built with ``announced=True`` reads at the announced stamp.
ANNOUNCED = (Source.REAR, Source.PARTNER)
_FIELD = {Source.FORE: 0, Source.REAR: 1, Source.PARTNER: 2, Source.STEERING: 3,
          Source.FORE2: 0, Source.REAR2: 1}
# how a planned tick reads a source (TickJoin._plan_for)
_MSG, _NONE, _LATEST = 0, 1, 2
_NEVER = 1 << 62          # next_tick of a leg lost for good


@dataclass(frozen=True, slots=True)
class ReadyTick:
    """A tick the leg can compute now: its state (as offered) and its inputs."""
    tick: int
    state: Any                          # whatever the caller offered (the node: CDR bytes)
    inputs: NeighbourInputs
    replaced: tuple[Source, ...] = ()   # missing at the deadline: the latest message used
    rejoin: str | None = None           # "rebuild" / "resume": the first tick after an outage


class TickJoin:
    """The lockstep inputs of one leg (segment, side); see the module docstring."""

    def __init__(self, cfg, segment: int, side: Side, deadline_s: float | None = None,
                 plan: FaultPlan | None = None, announced: bool = False):
        n = cfg.robot.segments
        if not 1 <= segment <= n:
            raise ValueError(f"segment must be in 1..{n}, got {segment}")
        if announced and plan:
            raise ValueError("a join with a fault plan reads every-tick messages (announced=False)")
        #: messages on change: the rear Contact and the partner's In-Mode-4 at the announced stamps
        self.announced = bool(announced)
        self.segment, self.side = segment, side
        self.deadline_s = cfg.sim.neighbour_deadline_s if deadline_s is None else float(deadline_s)
        plan = plan if plan else None
        self._plan = plan
        #: who sends each source (segment, side); None for the operator
        self.senders: dict[Source, tuple[int, Side] | None] = {
            Source.FORE: (segment - 1, side), Source.REAR: (segment + 1, side),
            Source.PARTNER: (segment, side.other), Source.STEERING: None,
            Source.FORE2: fore_relay(segment, side), Source.REAR2: rear_relay(segment, side, n)}
        relay_fore = plan is not None and segment > 1 and plan.ever_absent(segment - 1, side) \
            and self.senders[Source.FORE2] is not None
        relay_rear = plan is not None and segment < n and plan.ever_absent(segment + 1, side) \
            and self.senders[Source.REAR2] is not None
        self.needs: tuple[Source, ...] = tuple(s for s, need in (
            (Source.FORE, segment > 1), (Source.REAR, segment < n), (Source.PARTNER, True),
            (Source.STEERING, segment == 1), (Source.FORE2, relay_fore), (Source.REAR2, relay_rear)) if need)
        # neighbour buffers: tick -> message; tick -1 = the initial state of VI.A
        self._buffers: dict[Source, dict[int, Any]] = {s: {} for s in self.needs}
        if Source.FORE in self._buffers:
            self._buffers[Source.FORE][-1] = initial_outputs(cfg, segment - 1, side).fore_position
        if Source.REAR in self._buffers:
            self._buffers[Source.REAR][-1] = initial_outputs(cfg, segment + 1, side).contact
        self._buffers[Source.PARTNER][-1] = initial_outputs(cfg, segment, side.other).in_mode_4
        if Source.FORE2 in self._buffers:
            self._buffers[Source.FORE2][-1] = initial_outputs(cfg, *self.senders[Source.FORE2]).fore_position
        if Source.REAR2 in self._buffers:
            self._buffers[Source.REAR2][-1] = initial_outputs(cfg, *self.senders[Source.REAR2]).contact
        self._needed = [(s, self._buffers[s]) for s in self.needs]
        self._latest: dict[Source, Any] = {s: None for s in self.needs}
        self._states: dict[int, Any] = {}
        self._announces: dict[int, Announce] = {}      # tick -> the Announce its state came with
        self._used: dict[Source, int] = {s: -1 for s in ANNOUNCED}   # stamps last read (announced)
        self.next_tick = 0                       # the oldest tick not answered yet
        self.ticks_done = 0
        self.late: dict[str, int] = {}           # Source.label -> ticks answered with a stand-in
        self.waiting_since: float | None = None
        self.silent: set[Source] = set()         # replaced at a deadline, not heard from since
        self.duplicates: dict[str, int] = {}     # Source.label -> second messages of one tick
        #: planned: Source.label -> ticks whose message was absent, dropped or delayed by plan
        self.planned: dict[str, int] = {}
        self._own_outages = plan.outages_of(leg_name(segment, side)) if plan is not None else ()
        self._topics: dict[Source, str] = {}
        self._keep: dict[Source, int] = {}       # extra ticks of history a delayed topic needs
        if plan is not None:
            what = {Source.FORE: "position", Source.FORE2: "position", Source.REAR: "contact",
                    Source.REAR2: "contact", Source.PARTNER: "in_mode_4"}
            for src in self.needs:
                if src is Source.STEERING:
                    self._topics[src] = "/fcp/steering"
                else:
                    seg, sd = self.senders[src]
                    self._topics[src] = f"/fcp/{leg_name(seg, sd)}/{what[src]}"
            for f in plan.topic_faults:
                for src, topic in self._topics.items():
                    if topic == f.topic and f.kind == "delay":
                        self._keep[src] = max(self._keep.get(src, 0), f.delay)

    # ------------------------------------------------------------------ queries
    @property
    def waiting(self) -> bool:
        """A state is held back because a neighbour message is missing."""
        return self.waiting_since is not None

    def wants(self, source: Source, tick: int) -> bool:
        """Whether a message of ``source`` stamped ``tick`` can still be used: a state of a
        tick not answered yet, a neighbour message of the tick before it or later, a
        steering of that tick or later.  What it does not want, the caller need not decode."""
        if source is Source.STATE or source is Source.STEERING:
            return tick >= self.next_tick
        if self.announced and source in ANNOUNCED:
            return tick >= self._used[source]   # not older than the one last read
        return tick >= self.next_tick - 1 - (self._keep.get(source, 0) if self._keep else 0)

    @property
    def horizon(self) -> int | None:
        """The newest tick this join knows of: the newest state offered, or the next tick to
        answer; None before it has seen any state (a message's stamp cannot be judged yet,
        e.g. the history a restarted leg receives from transient-local publishers)."""
        if self._states:
            return max(self.next_tick, max(self._states))
        if self.ticks_done == 0 and self.next_tick == 0:
            return None
        return self.next_tick

    def missing(self) -> list[Source]:
        """The neighbour messages the newest waiting state still lacks (empty: none waits)."""
        if not self._states:
            return []
        k = max(self._states)
        if self._plan is not None:
            return [s for s, _field, _b, how, t in self._plan_for(k) if how == _MSG and t not in self._buffers[s]]
        if self.announced:
            return [s for s, b in self._needed if self._stamp(s, k) not in b]
        return [s for s, _b in self._needed if self.wanted_tick(s, k) not in self._buffers[s]]

    def own_outage(self, tick: int):
        """The planned outage of this leg covering ``tick``, if any."""
        for o in self._own_outages:
            if o.covers(tick):
                return o
        return None

    # ------------------------------------------------------------------ input
    def offer(self, source: Source, tick: int, message: Any, now: float = 0.0,
              announce: Announce | None = None) -> ReadyTick | None:
        """Take one message (a state with its ``announce``: what the neighbours published
        after tick-1, read by a join built with ``announced=True``); returns the tick it
        completes, if any (at most one)."""
        if source is Source.STATE:
            if tick < self.next_tick:
                return None                      # a duplicate or stale state
            if self._own_outages:
                o = self.own_outage(tick)
                if o is not None:                # planned out: never answered
                    end = o.end if o.end is not None else _NEVER   # lost for good: wants nothing
                    if end > self.next_tick:
                        self.next_tick = end
                    return None
            if tick in self._states:
                self.duplicates["state"] = self.duplicates.get("state", 0) + 1
                return None
            self._states[tick] = message
            if self.announced:
                self._announces[tick] = announce if announce is not None else Announce()
        else:
            buffer = self._buffers.get(source)
            if buffer is None:
                raise ValueError(f"leg {self.side.value}{self.segment} has no {source.label} neighbour")
            if not self.wants(source, tick):
                return None                      # older than what the next tick reads
            if tick in buffer:
                self.duplicates[source.label] = self.duplicates.get(source.label, 0) + 1
                return None                      # the first one stays
            buffer[tick] = message
            if self.silent and source in self.silent:
                self.silent.discard(source)      # it speaks again
            if not self._states:
                return None                      # no state to answer yet
        return self._join(now, force=False)

    def silence(self, source: Source, now: float = 0.0) -> ReadyTick | None:
        """``source``'s sender is known to be gone (the launcher saw it exit): do not wait
        for it (its latest message stands in) until it speaks again; answers a state
        that waited for it alone."""
        if source not in self._buffers:
            return None
        self.silent.add(source)
        return self._join(now, force=False) if self._states else None

    def expire(self, now: float) -> ReadyTick | None:
        """The caller's deadline call: once the waiting state has waited ``deadline_s``,
        answer it with the latest message of each missing neighbour."""
        if self.waiting_since is None or now - self.waiting_since < self.deadline_s * DEADLINE_TOLERANCE:
            return None
        return self._join(now, force=True)

    # ------------------------------------------------------------------ the join
    @staticmethod
    def wanted_tick(source: Source, k: int) -> int:
        """The stamp of the ``source`` message tick k is computed from."""
        return k if source is Source.STEERING else k - 1

    def _join(self, now: float, force: bool) -> ReadyTick | None:
        states = self._states
        if not states:
            return None
        k = max(states) if len(states) > 1 else next(iter(states))
        if self._plan is not None:
            return self._join_planned(k, now, force)
        got: list[Any] = [None, None, None, None]     # NeighbourInputs' fields, by Source
        missing: tuple[Source, ...] = ()
        announced = self._announced_stamps(k) if self.announced else None
        for s, b in self._needed:
            m = b.get(announced[s] if announced is not None and s in announced else
                      (k if s is Source.STEERING else k - 1))
            if m is None:
                missing += (s,)
            else:
                got[s] = m
        if missing:
            if not force and not (self.silent and all(s in self.silent for s in missing)):
                if self.waiting_since is None:
                    self.waiting_since = now
                return None
            for s in missing:                    # deadline passed: the latest message received
                got[s] = self._stand_in(s)
        return self._answer(k, got, missing, (), announced)

    def _stamp(self, s: Source, k: int) -> int:
        """The stamp of the ``s`` message tick k reads (a join built with ``announced``)."""
        if s in ANNOUNCED:
            return self._announced_stamps(k)[s]
        return k if s is Source.STEERING else k - 1

    def _announced_stamps(self, k: int) -> dict[Source, int]:
        """Source -> the announced stamp tick k reads (never older than the one last read:
        a command the simulator missed may announce an older one)."""
        a = self._announces.get(k) or Announce()
        used = self._used
        return {Source.REAR: max(a.rear_contact_tick, used[Source.REAR]),
                Source.PARTNER: max(a.partner_in_mode_4_tick, used[Source.PARTNER])}

    def _stand_in(self, s: Source) -> Any:
        """The latest message of ``s`` for a tick answered without its own; ``s`` is silent
        from now on (later ticks do not wait for it)."""
        b = self._buffers[s]
        self.late[s.label] = self.late.get(s.label, 0) + 1
        self.silent.add(s)
        return b[max(b)] if b else self._latest[s]

    def _answer(self, k: int, got: list, missing: tuple, unused: tuple,
                announced: dict[Source, int] | None = None) -> ReadyTick:
        self.waiting_since = None
        state = self._states.pop(k)
        self._states.clear()                     # older unanswered states are never answered
        if self.announced:
            self._announces.clear()
        rejoin = None
        if k > 0 and self.ticks_done == 0:
            rejoin = "rebuild"                   # a fresh join: a (re)started leg joins late
        elif self._own_outages and any(o.end == k for o in self._own_outages):
            rejoin = "resume"
        self._keep_only_what_later_ticks_use(k, unused, announced)
        self.next_tick = k + 1
        self.ticks_done += 1
        return ReadyTick(k, state, NeighbourInputs(*got), missing, rejoin)

    def _plan_for(self, k: int) -> list[tuple]:
        """How tick k reads each source under the plan: (source, field, buffer, how, stamp)
        -- how: _MSG (the message stamped ``stamp`` is needed; a delayed topic's is
        ``delay`` ticks older), _NONE (absent: None), _LATEST (dropped, or the operator
        is out: the latest one before)."""
        plan = self._plan
        out = []
        relayed = {Source.FORE2: False, Source.REAR2: False}
        for s in self.needs:
            if s is Source.STATE:
                continue
            stamp = k if s is Source.STEERING else k - 1
            if s in relayed:
                if not relayed[s]:
                    continue                     # only read for an absent fore / rear leg
            elif s is Source.STEERING:
                if plan.outage("operator", stamp) is not None:
                    out.append((s, 3, self._buffers[s], _LATEST, stamp))
                    continue
            elif plan.absent(*self.senders[s], stamp):
                relay = {Source.FORE: Source.FORE2, Source.REAR: Source.REAR2}.get(s)
                if relay is not None and relay in self._buffers \
                        and not plan.absent(*self.senders[relay], stamp):
                    relayed[relay] = True
                    # the relay source comes after the base source in self.needs
                else:
                    out.append((s, _FIELD[s], self._buffers[s], _NONE, stamp))
                continue
            fault = plan.topic_fault(self._topics[s], stamp)
            if fault is not None:
                if fault.kind == "drop":
                    out.append((s, _FIELD[s], self._buffers[s], _LATEST, stamp))
                    continue
                stamp -= fault.delay
            out.append((s, _FIELD[s], self._buffers[s], _MSG, stamp))
        return out

    def _join_planned(self, k: int, now: float, force: bool) -> ReadyTick | None:
        got: list[Any] = [None, None, None, None]
        missing: tuple[Source, ...] = ()
        unused: tuple[Source, ...] = ()          # stand-ins whose buffered message must not become latest
        reads = self._plan_for(k)
        for s, fi, b, how, stamp in reads:
            if how == _MSG:
                m = b.get(stamp)
                if m is None:
                    missing += (s,)
                else:
                    if stamp != (k if s is Source.STEERING else k - 1) or s is Source.FORE2 or s is Source.REAR2:
                        self._count_planned(s)             # delayed, or relayed around an absent leg
                    got[fi] = m
            elif how == _LATEST:
                got[fi] = self._latest[s]
                unused += (s,)
                self._count_planned(s)
            else:
                self._count_planned(s)
        if missing:
            if not force and not (self.silent and all(s in self.silent for s in missing)):
                if self.waiting_since is None:
                    self.waiting_since = now
                return None
            for s in missing:
                got[_FIELD[s]] = self._stand_in(s)
        return self._answer(k, got, missing, unused)

    def _count_planned(self, s: Source) -> None:
        self.planned[s.label] = self.planned.get(s.label, 0) + 1

    def _keep_only_what_later_ticks_use(self, k: int, unused: tuple = (),
                                        announced: dict[Source, int] | None = None) -> None:
        """Remember the message each neighbour sent for tick k (the stand-in for a later
        deadline) and drop everything older than what tick k+1 reads (announced: the
        stamp tick k read, or a later one)."""
        keep = self._keep
        for s, b in self._needed:
            if announced is not None and s in announced:
                used = announced[s]
                m = b.get(used)
                if m is not None:
                    self._latest[s] = m
                    self._used[s] = used         # a later tick reads this one or a newer one
                for t in [t for t in b if t < self._used[s]]:
                    del b[t]
                continue
            if not b:
                continue
            used = k if s is Source.STEERING else k - 1
            m = b.get(used)
            if m is not None and not (unused and s in unused):
                self._latest[s] = m
            if keep:
                used -= keep.get(s, 0)
            for t in [t for t in b if t <= used]:
                del b[t]


class Outbox:
    """What one leg (segment, side) publishes after each tick -- the sender side of the
    messages on change (module docstring) -- and its :class:`Published` stamps.

    :meth:`after_tick` returns the messages to publish after tick k besides the command,
    as (what, message) with ``what`` one of ``"in_mode_4"``, ``"position"`` (every tick,
    segment < N, unless ``position_in_command``) and ``"contact"`` (segment > 1), in that
    order: Contact when its contact_count changed, In-Mode-4 when in_mode_4 or
    ready_to_leave changed (the only fields a receiver reads; core/automaton.py),
    everything after the first tick of a (re)started leg (``fresh``: its neighbours may
    hold older content than the initial one) and, with ``every_tick``, everything after
    every tick.  With ``position_in_command`` (``sim.fore_position: in_command``) the
    position rides in the leg's LegCommand of the same tick, which the rear leg reads
    too: no message of its own (:meth:`carried` is what the rear leg receives)."""

    def __init__(self, cfg, segment: int, side: Side, every_tick: bool = False,
                 position_in_command: bool = False):
        n = cfg.robot.segments
        self.segment, self.side = segment, side
        self.has_rear, self.has_fore = segment < n, segment > 1
        self.every_tick = bool(every_tick)
        self.position_in_command = bool(position_in_command)
        init = initial_outputs(cfg, segment, side)
        self._contact = init.contact.contact_count                 # the content last sent
        self._in_mode_4 = (bool(init.in_mode_4.in_mode_4), bool(init.in_mode_4.ready_to_leave))
        self.published = Published()
        #: messages sent so far, by kind ("position", "contact", "in_mode_4")
        self.sent = {"position": 0, "contact": 0, "in_mode_4": 0}

    def after_tick(self, k: int, outputs, fresh: bool = False) -> list[tuple[str, Any]]:
        """Record tick k's outputs (LegOutputs); the messages to publish now."""
        out = []
        every = self.every_tick or fresh
        contact_tick, in_mode_4_tick = self.published.contact_tick, self.published.in_mode_4_tick
        m = outputs.in_mode_4
        key = (bool(m.in_mode_4), bool(m.ready_to_leave))
        if every or key != self._in_mode_4:
            self._in_mode_4 = key
            in_mode_4_tick = k
            out.append(("in_mode_4", m))
        if self.has_rear and not self.position_in_command:
            out.append(("position", outputs.fore_position))
        if self.has_fore:
            c = outputs.contact.contact_count
            if every or c != self._contact:
                self._contact = c
                contact_tick = k
                out.append(("contact", outputs.contact))
        self.published = Published(contact_tick, in_mode_4_tick)
        for what, _ in out:
            self.sent[what] += 1
        return out

    def carried(self, outputs):
        """The ForeLegPosition the rear leg reads out of this tick's LegCommand (None: it
        has its own message, or no leg reads it)."""
        return outputs.fore_position if self.position_in_command and self.has_rear else None
