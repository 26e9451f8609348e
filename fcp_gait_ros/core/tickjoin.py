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
from fcp_gait_ros.core.frames import Side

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

    @property
    def label(self) -> str:
        """"fore", "rear", "partner", "steering" or "state" (logs, :attr:`TickJoin.late`)."""
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class ReadyTick:
    """A tick the leg can compute now: its state (as offered) and its inputs."""
    tick: int
    state: Any                          # whatever the caller offered (the node: CDR bytes)
    inputs: NeighbourInputs
    replaced: tuple[Source, ...] = ()   # missing at the deadline: the latest message used


class TickJoin:
    """The lockstep inputs of one leg (segment, side); see the module docstring."""

    def __init__(self, cfg, segment: int, side: Side, deadline_s: float | None = None):
        n = cfg.robot.segments
        if not 1 <= segment <= n:
            raise ValueError(f"segment must be in 1..{n}, got {segment}")
        self.segment, self.side = segment, side
        self.deadline_s = cfg.sim.neighbour_deadline_s if deadline_s is None else float(deadline_s)
        self.needs: tuple[Source, ...] = tuple(s for s, need in (
            (Source.FORE, segment > 1), (Source.REAR, segment < n), (Source.PARTNER, True),
            (Source.STEERING, segment == 1)) if need)
        # neighbour buffers: tick -> message; tick -1 = the initial state of VI.A
        self._buffers: dict[Source, dict[int, Any]] = {s: {} for s in self.needs}
        if Source.FORE in self._buffers:
            self._buffers[Source.FORE][-1] = initial_outputs(cfg, segment - 1, side).fore_position
        if Source.REAR in self._buffers:
            self._buffers[Source.REAR][-1] = initial_outputs(cfg, segment + 1, side).contact
        self._buffers[Source.PARTNER][-1] = initial_outputs(cfg, segment, side.other).in_mode_4
        self._needed = [(s, self._buffers[s]) for s in self.needs]
        self._latest: dict[Source, Any] = {s: None for s in self.needs}
        self._states: dict[int, Any] = {}
        self.next_tick = 0                       # the oldest tick not answered yet
        self.ticks_done = 0
        self.late: dict[str, int] = {}           # Source.label -> ticks answered with a stand-in
        self.waiting_since: float | None = None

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
        return tick >= self.next_tick - 1

    def missing(self) -> list[Source]:
        """The neighbour messages the newest waiting state still lacks (empty: none waits)."""
        if not self._states:
            return []
        k = max(self._states)
        return [s for s in self.needs if self.wanted_tick(s, k) not in self._buffers[s]]

    # ------------------------------------------------------------------ input
    def offer(self, source: Source, tick: int, message: Any, now: float = 0.0) -> ReadyTick | None:
        """Take one message; returns the tick it completes, if any (at most one)."""
        if source is Source.STATE:
            if tick < self.next_tick:
                return None                      # a duplicate or stale state
            self._states[tick] = message
        else:
            buffer = self._buffers.get(source)
            if buffer is None:
                raise ValueError(f"leg {self.side.value}{self.segment} has no {source.label} neighbour")
            if tick < (self.next_tick if source is Source.STEERING else self.next_tick - 1):
                return None                      # older than what the next tick reads (wants)
            buffer[tick] = message
            if not self._states:
                return None                      # no state to answer yet
        return self._join(now, force=False)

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
        got: list[Any] = [None, None, None, None]     # NeighbourInputs' fields, by Source
        missing: tuple[Source, ...] = ()
        for s, b in self._needed:
            m = b.get(k if s is Source.STEERING else k - 1)
            if m is None:
                missing += (s,)
            else:
                got[s] = m
        if missing:
            if not force:
                if self.waiting_since is None:
                    self.waiting_since = now
                return None
            for s in missing:                    # deadline passed: the latest message received
                b = self._buffers[s]
                got[s] = b[max(b)] if b else self._latest[s]
                self.late[s.label] = self.late.get(s.label, 0) + 1
        self.waiting_since = None
        state = states.pop(k)
        states.clear()                           # older unanswered states are never answered
        self._keep_only_what_later_ticks_use(k)
        self.next_tick = k + 1
        self.ticks_done += 1
        return ReadyTick(k, state, NeighbourInputs(*got), missing)

    def _keep_only_what_later_ticks_use(self, k: int) -> None:
        """Remember the message each neighbour sent for tick k (the stand-in for a later
        deadline) and drop everything older than what tick k+1 reads."""
        for s, b in self._needed:
            if not b:
                continue
            used = k if s is Source.STEERING else k - 1
            m = b.get(used)
            if m is not None:
                self._latest[s] = m
            for t in [t for t in b if t <= used]:
                del b[t]
