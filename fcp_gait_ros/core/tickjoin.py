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

__all__ = ["Source", "ReadyTick", "TickJoin", "DEADLINE_TOLERANCE"]

#: A wait counts as expired at this fraction of the deadline: a one-shot timer of exactly
#: the deadline may fire a hair early.
DEADLINE_TOLERANCE = 0.999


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
        return self.name.lower()

    @property
    def field(self) -> int:
        """The NeighbourInputs field a message of this source fills (FORE2 the fore, ...)."""
        return _FIELD[self]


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
                 plan: FaultPlan | None = None):
        n = cfg.robot.segments
        if not 1 <= segment <= n:
            raise ValueError(f"segment must be in 1..{n}, got {segment}")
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
        return tick >= self.next_tick - 1 - (self._keep.get(source, 0) if self._keep else 0)

    def missing(self) -> list[Source]:
        """The neighbour messages the newest waiting state still lacks (empty: none waits)."""
        if not self._states:
            return []
        k = max(self._states)
        if self._plan is not None:
            return [s for s, _field, _b, how, t in self._plan_for(k) if how == _MSG and t not in self._buffers[s]]
        return [s for s, _b in self._needed if self.wanted_tick(s, k) not in self._buffers[s]]

    def own_outage(self, tick: int):
        """The planned outage of this leg covering ``tick``, if any."""
        for o in self._own_outages:
            if o.covers(tick):
                return o
        return None

    # ------------------------------------------------------------------ input
    def offer(self, source: Source, tick: int, message: Any, now: float = 0.0) -> ReadyTick | None:
        """Take one message; returns the tick it completes, if any (at most one)."""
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
        for s, b in self._needed:
            m = b.get(k if s is Source.STEERING else k - 1)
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
        return self._answer(k, got, missing, ())

    def _stand_in(self, s: Source) -> Any:
        """The latest message of ``s`` for a tick answered without its own; ``s`` is silent
        from now on (later ticks do not wait for it)."""
        b = self._buffers[s]
        self.late[s.label] = self.late.get(s.label, 0) + 1
        self.silent.add(s)
        return b[max(b)] if b else self._latest[s]

    def _answer(self, k: int, got: list, missing: tuple, unused: tuple) -> ReadyTick:
        self.waiting_since = None
        state = self._states.pop(k)
        self._states.clear()                     # older unanswered states are never answered
        rejoin = None
        if k > 0 and self.ticks_done == 0:
            rejoin = "rebuild"                   # a fresh join: a (re)started leg joins late
        elif self._own_outages and any(o.end == k for o in self._own_outages):
            rejoin = "resume"
        self._keep_only_what_later_ticks_use(k, unused)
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

    def _keep_only_what_later_ticks_use(self, k: int, unused: tuple = ()) -> None:
        """Remember the message each neighbour sent for tick k (the stand-in for a later
        deadline) and drop everything older than what tick k+1 reads."""
        keep = self._keep
        for s, b in self._needed:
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
