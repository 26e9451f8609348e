"""Mealy automata of FCP gait control (section IV, Fig. 7): first, middle and end legs.

Each leg owns one automaton.  Once per control sample (tick k) it receives only

* its own leg state of tick k (tip, touchdown, phi_i / psi_i, own trunk pose),
* the fore leg's position message of tick k-1 (tip P_{i-1}, mode, Delta_{i-1}),
* the rear leg's Contact message of tick k-1 (a landing counter),
* the coupled leg's In-Mode-4 message of tick k-1,
* for the first legs, the operator's steering command for tick k,

fires at most one transition (6) ``inEvent[guard]/outEvent; ...`` -- transitions with an
input event are tried before guard-only ones -- and then performs the actions of the mode
it is in (Get, Update, In Mode 4, the desired tip of section III).  There is no global
state and no object shared between legs; everything crosses as message values.

Readings of the paper (docs/paper-notes.md):

* Input events.  ``Contact`` occurs when the rear leg's landing counter has grown;
  ``Touchdown`` when the own tip senses ground.  An event whose guard is false stays
  pending until the transition fires (otherwise a landing seen while the partner swings
  would be lost and the leg would never lift again).
* In-Mode-4 guard.  The message couples the two legs of one segment and the 4 -> 1 guard
  is "the partner IS in mode 4" (``partner_in_stance``), which achieves the stated purpose
  "to avoid the both legs being the swing phase simultaneously"; the literal wording
  ("does not receive") is kept selectable as ``literal``.  Because the partner's message is
  one tick old, both legs could leave in the same tick; a one-tick announce step breaks
  the tie: a leg leaves at tick k only if it announced ``ready_to_leave`` at k-1, and when
  both announced, the leg with priority (left on odd segments, right on even ones) goes
  first.
* The 2 -> 3 guard of middle/end legs requires the fore leg to be in mode 4: P_{i-1}
  of eq. (2) is a *contact* point; and it holds once the fore tip has passed the front
  face of A_i (control_area.fore_tip_in_area1).  P_new_i is kept inside A_i, "the area in
  which the leg tip is permitted to contact a terrain".
* Tie-break.  When both coupled legs announced in the same tick, the one that has left
  stance fewer times goes first -- each leg counts its partner's departures from the
  In-Mode-4 messages it receives every tick -- and equal counts fall back to left legs
  on odd segments, right legs on even ones.  A fixed priority lets the same side lead
  every relay wave, which was measured to yaw the robot toward that side.
* Events are :class:`Event` members; a transition's output events run through one
  table keyed by them (``_OUTPUT_ACTIONS``).

Faults (docs/graph.md, "Failure model"; none of this acts in a run without faults):

* Rejoin.  :meth:`LegAutomaton.rebuild` makes a fresh automaton (a restarted leg node)
  agree with what it observes at its first tick: in contact it is in stance (mode 4);
  in the air a middle or end leg approaches (mode 3) the point eq. (2) gives from its
  fore leg's contact point, or waits at P_up (mode 2) while the fore leg swings; a
  first leg in the air allocates a new P_new_1 and waits for it (mode 2).  It takes
  the rear leg's landing count as seen, Delta_i from its fore leg (first legs: the
  operator), and restarts the departure counts of the In-Mode-4 tie-break.
  :meth:`LegAutomaton.on_rejoin` is the same restart of those counts for a leg that
  was stopped and resumes with its own state.
* A neighbour absent (None in NeighbourInputs, or a message from another leg than the
  usual one: core/tickjoin.py relays around an absent leg).  A fore position from
  further ahead (or, behind an absent first leg, the other first leg's, mirrored, with
  its Delta_1 asymmetry mirrored too: :meth:`LegAutomaton._inherited_delta`) is
  carried through eq. (2) once per segment between, with this leg's own phi_i / psi_i
  for each (the joints between are not observed): the new contact point lies 2R
  further back per segment, 4R behind the leg two ahead, and is kept in A_i; the 2 -> 3
  guard (and lift_when_fore_ready) asks whether that leg's tip has entered Area 1 of the
  absent leg -- this leg steps when the absent one would have.  A rear
  Contact from another leg than before, or a landing count that went down (a restarted
  rear leg), is taken as the new baseline, not as a landing.  Without a rear leg (a
  middle or first leg whose rear leg is absent and has none behind it) the leg leaves
  stance at the End line, as an end leg does.  Without a coupled leg the leg does not
  wait for it; when it is back, both restart their departure counts.
* The tie-break cannot deadlock: when both coupled legs have announced for
  TIE_BREAK_TICKS ticks and neither left (departure counts that disagree after a
  rejoin), the leg with priority goes.

Paper and ours.  The set points of modes 3 and 4 are the paper's laws composed with our
named mechanisms (core/mechanisms.py: :class:`~fcp_gait_ros.core.mechanisms.StanceLaw`,
:class:`~fcp_gait_ros.core.mechanisms.ApproachLaw`); the additions to the guards
(lift when the fore point is in reach, the fore-ready and reach timeouts) and the first
legs' heading holds are on only where :func:`~fcp_gait_ros.core.mechanisms.mechanisms_of`
says so.  Each is marked "Ours" below; config/paper.yaml switches them off.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum, IntEnum

import numpy as np

from fcp_gait_ros.core import modes
from fcp_gait_ros.core.allocation import new_first_contact_point, turn_angle
from fcp_gait_ros.core.control_area import clamp_to_area, control_area, fore_tip_in_area1
from fcp_gait_ros.core.frames import Side, fore_to_leg, leg_axes, leg_origin
from fcp_gait_ros.core.linalg import matvec, matvec_t, norm
from fcp_gait_ros.core.mechanisms import ApproachLaw, Mechanism, mechanisms_of, stance_law
from fcp_gait_ros.core.messages import (
    NAN3,
    AllocationMode,
    Command,
    Contact,
    ForeLegPosition,
    InMode4,
    LegState,
    SteeringCommand,
)
from fcp_gait_ros.core.pose import trunk_to_world, world_to_trunk, wrap_angle, yaw_of
from fcp_gait_ros.core.steering import HeadingTracker, TrackerGains

__all__ = ["Mode", "Role", "Event", "role_of", "Transition", "NeighbourInputs", "TickResult",
           "LegAutomaton", "FirstLegAutomaton", "MiddleLegAutomaton", "EndLegAutomaton",
           "make_automaton", "has_priority", "TIE_BREAK_TICKS"]

#: Ticks both coupled legs may announce without either leaving before the one with
#: priority goes (a disagreement of departure counts after a rejoin; never in a run
#: without faults, where the tie is decided in the tick both announced).
TIE_BREAK_TICKS = 3


class Mode(IntEnum):
    """Control modes of section III (the states of Fig. 7)."""
    LEAVING = 1      # swing phase 1: leaving the contact point for P_up
    MIDAIR = 2       # swing phase 2: staying at P_up
    APPROACHING = 3  # swing phase 3: approaching the new contact point
    STANCE = 4       # stance phase: eq. (5)


class Role(Enum):
    FIRST = "first"
    MIDDLE = "middle"
    END = "end"


class Event(Enum):
    """The events of Fig. 7 and eq. (6): input events (``Contact``, ``Touchdown``) and the
    output events of transitions and modes."""
    CONTACT = "Contact"                # in: the rear leg's landing counter grew; out: landed
    TOUCHDOWN = "Touchdown"            # in: the own tip senses ground
    INHERIT_DELTA = "InheritDelta"     # out: Delta_i := Delta_{i-1} (first legs: the operator's)
    CONSUME_CONTACT = "ConsumeContact"  # out: the rear Contact that let the leg leave is used up
    ALLOCATE = "Allocate"              # out, first legs: produce P_new_1
    REACH = "Reach"                    # out, first legs entering mode 3
    UPDATE = "Update"                  # out: Update(P_new_i), eq. (2) (entering and in mode 3)
    GET = "Get"                        # mode 2: Get(P_{i-1})
    IN_MODE_4 = "InMode4"              # mode 4: the In-Mode-4 message


def role_of(segment: int, segments: int) -> Role:
    if not 1 <= segment <= segments:
        raise ValueError(f"segment must be in 1..{segments}, got {segment}")
    return Role.FIRST if segment == 1 else Role.END if segment == segments else Role.MIDDLE


def has_priority(segment: int, side: Side) -> bool:
    """Tie-break of the In-Mode-4 handshake: left legs on odd segments, right on even."""
    return (side is Side.LEFT) == (segment % 2 == 1)


@dataclass(slots=True)
class NeighbourInputs:
    """The neighbour messages of tick k-1 (and the steering for tick k) a leg uses at
    tick k; None where it has none."""
    fore: ForeLegPosition | None = None
    rear: Contact | None = None
    partner: InMode4 | None = None
    steering: SteeringCommand | None = None


@dataclass(slots=True)
class TickResult:
    """What one tick of an automaton produced."""
    mode: Mode
    desired_tip: np.ndarray                 # [m] in C_i^s
    fired: Transition | None           # the transition taken this tick, if any
    out_events: tuple[Event, ...]           # output events of that transition and the mode
    fore_position: ForeLegPosition          # -> rear leg
    contact: Contact                        # -> fore leg
    in_mode_4: InMode4                      # -> coupled leg
    at_rest: bool = False                   # ours (rest_when_stopped): in stance with Delta_i = 0


@dataclass(frozen=True)
class Transition:
    """inEvent[guard]/outEvent; ... of eq. (6)."""
    source: Mode
    target: Mode
    in_event: Event | None               # Event.CONTACT, Event.TOUCHDOWN or None
    guard: Callable[[LegAutomaton, _Tick], bool]
    out_events: tuple[Event, ...]
    label: str

    def __post_init__(self):
        if self.in_event is not None and self.in_event not in (Event.CONTACT, Event.TOUCHDOWN):
            raise ValueError(f"transition {self.label!r}: {self.in_event!r} is not an input event")
        unknown = [e for e in self.out_events if e not in _OUTPUT_ACTIONS]
        if unknown:
            raise ValueError(f"transition {self.label!r}: no output action for {unknown}")

    def enabled(self, automaton: LegAutomaton, tick: _Tick) -> bool:
        if self.in_event is not None and self.in_event not in tick.events:
            return False
        return self.guard(automaton, tick)


@dataclass(slots=True)
class _Tick:
    state: LegState
    inputs: NeighbourInputs
    events: tuple[Event, ...]               # the input events of this tick


# ----------------------------------------------------------------------------- guards

def _reached_midair(a: LegAutomaton, t: _Tick) -> bool:
    d = t.state.tip_position - a.midair
    return norm(d) < a.gait.midair_tolerance_m


def _at_rest(a: LegAutomaton) -> bool:
    """Ours (rest_when_stopped): Delta_i is 0 -- the leg is at rest (no new step; in the air it lands at once)."""
    return a.rest_when_stopped and a.propulsion_distance <= 0.0


def _fore_tip_in_area1(a: LegAutomaton, t: _Tick) -> bool:
    """The 2 -> 3 guard of legs 2..N.  Ours (rest_when_stopped): at rest also as soon as
    the fore leg stands -- the body will not bring its point closer, and Update clamps
    P_new_i into A_i."""
    fore = t.inputs.fore
    if fore is None or fore.mode != Mode.STANCE:
        return False
    if _at_rest(a):
        return True
    point = fore.contact_point
    if fore.segment != a.segment - 1 or fore.side is not a.side:
        # as the absent leg in front would see it: in Area 1 of that leg
        point = a._relayed(fore, t.state, steps=max(0, a.segment - fore.segment - 2), offset=False)
    return fore_tip_in_area1(a.cfg, point, t.state.intersegment_yaw,
                             t.state.intersegment_pitch, a.side)


def _fore_tip_in_area1_or_waited(a: LegAutomaton, t: _Tick) -> bool:
    """The 2 -> 3 guard of legs 2..N (:func:`_fore_tip_in_area1`).  Ours (midair_timeout):
    also once the leg has waited gait.midair_timeout_s at P_up with its fore leg standing
    -- a body that cannot advance never brings the fore point in, and a leg hanging at
    P_up keeps its coupled leg in mode 4 (the In-Mode-4 guard): the whole body waits.  It
    then approaches the fore point clamped into its own A_i (Update)."""
    if _fore_tip_in_area1(a, t):
        return True
    fore = t.inputs.fore
    return (a.midair_timeout and fore is not None and fore.mode == Mode.STANCE
            and a.ticks_in_mode * a.cfg.sim.control_dt_s >= a.gait.midair_timeout_s)


def _new_point_in_area(a: LegAutomaton, t: _Tick) -> bool:
    """P_new_1 has entered A_1 "when the robot moves forward" (V.A): its footprint (x, y)
    lies in A_1's; its depth is the terrain's, which a climbing or pitched head may see
    outside A_1's depth range (the landing search then finds the ground).
    Ours (reach_timeout): also once the leg has waited gait.allocation.reach_timeout_s in
    mode 2 (a head that cannot advance never brings the point in)."""
    if a.p_new_odom is None:
        return False
    p = a._first_point_in_leg(t.state)
    lower, upper = a._footprint_bounds()
    if all(lo <= float(v) <= hi for v, lo, hi in zip(p[:2], lower, upper)):
        return True
    if _at_rest(a):         # ours (rest_when_stopped): land now, _reach pulls the point into A_1
        return True
    return a.reach_timeout and a.ticks_in_mode * a.cfg.sim.control_dt_s >= a.gait.allocation.reach_timeout_s


def _always(a: LegAutomaton, t: _Tick) -> bool:
    return True


def _may_leave(a: LegAutomaton, t: _Tick) -> bool:
    """The In-Mode-4 guard of the 4 -> 1 transition (see module docstring)."""
    partner = t.inputs.partner
    partner_in_stance = partner is None or partner.in_mode_4
    if a.gait.in_mode_4_guard == "literal":
        return not partner_in_stance
    if not (a.announced and partner_in_stance):
        return False
    if partner is None or not partner.ready_to_leave:
        return True
    if a.leave_count != a.partner_leave_count:    # fairness: fewer departures go first
        if a.leave_count < a.partner_leave_count:
            return True
        return a.priority and a.both_ready_ticks >= TIE_BREAK_TICKS   # counts that disagree
    return a.priority


def _end_line_and_may_leave(a: LegAutomaton, t: _Tick) -> bool:
    return a._exit_condition(t) and _may_leave(a, t)


class LegAutomaton:
    """Common machinery of the three automata; subclasses give the transition table."""

    role: Role
    TRANSITIONS: tuple[Transition, ...] = ()

    def __init__(self, cfg, segment: int, side: Side):
        self.cfg, self.gait = cfg, cfg.gait
        self.segment, self.side = segment, side
        self.priority = has_priority(segment, side)
        self.midair = modes.midair_point(self.gait, side)
        self.target = modes.target_point(self.gait, side)
        self.area = control_area(cfg)
        self.mechanisms = on = mechanisms_of(self.gait)              # ours, where switched on
        self.lift_when_fore_ready = Mechanism.LIFT_WHEN_FORE_READY in on and self.role is not Role.FIRST
        self.fore_ready_timeout = Mechanism.FORE_READY_TIMEOUT in on
        self.fore_ready_latch = Mechanism.FORE_READY_LATCH in on and self.lift_when_fore_ready
        self.reach_timeout = Mechanism.REACH_TIMEOUT in on
        self.midair_timeout = Mechanism.MIDAIR_TIMEOUT in on and self.role is not Role.FIRST
        self.relay_every_tick = Mechanism.DELTA_RELAY_EVERY_TICK in on     # ours
        self.rest_when_stopped = Mechanism.REST_WHEN_STOPPED in on         # ours
        self.asymmetry_decay = (self.gait.steering.asymmetry_decay
                                if Mechanism.DELTA_RELAY_EVERY_TICK in on else 1.0)
        self.speed_distance = math.nan                           # the speed part of Delta, relayed
        self.stance = stance_law(self.gait, side, on)               # mode 4: eq. (5) + ours
        self.approach = ApproachLaw(self.gait, side, self._approach_height(), cfg.sim.control_dt_s)
        self.mode = Mode.STANCE                      # VI.A: every leg starts in mode 4
        self.propulsion_distance = self.gait.propulsion.straight_m   # Delta_i
        self.relay_distance: float | None = None                 # Delta told to the rear leg (None: Delta_i)
        self.rest_point: np.ndarray | None = None                # stance at rest: the tip held (ours)
        self.rest_landing_below = Mechanism.REST_LANDING_BELOW in on      # ours
        self.rest_landing: np.ndarray | None = None              # mode 3 at rest, "below": the point
        self.p_new: np.ndarray = modes.initial_tip(self.gait)       # P_new_i in C_i^s
        self.p_new_odom: np.ndarray | None = None                # first legs: P_new_1 in odom
        self.fore_seen: np.ndarray | None = None                 # Get(P_{i-1})
        self.contact_count = 0                                      # landings so far
        self.rear_count_seen = 0                                    # rear landings consumed
        self.announced = False                                      # ready_to_leave sent at k-1
        self.leave_count = 0                                        # times mode 4 was left
        self.partner_leave_count = 0                                # ... by the coupled leg
        self.partner_was_in_stance = True
        self.ticks_in_mode = 0
        self.fore_wait_ticks = 0                                    # stance: ticks waiting for the fore point
        # faults (module docstring): whose Contact the counts are from, an absent partner,
        # ticks both coupled legs announced
        self.rear_from: tuple[int, Side] = (segment + 1, side)
        self.partner_absent = False
        self.both_ready_ticks = 0

    # -- events --------------------------------------------------------------------
    def _events(self, state: LegState, inputs: NeighbourInputs) -> tuple[Event, ...]:
        rear = inputs.rear
        if rear is not None:
            if rear.segment != self.rear_from[0] or rear.side is not self.rear_from[1] \
                    or rear.contact_count < self.rear_count_seen:
                self._resync_rear(rear)          # another rear leg, or a restarted one
            contact = rear.contact_count > self.rear_count_seen
        else:
            # no rear leg in front of the End line: an absent rear leg with none behind it
            contact = self.role is not Role.END and \
                modes.crossed_end_line(state.tip_position, self.side, self.gait.end_line_x_m)
        if contact:
            return (Event.CONTACT, Event.TOUCHDOWN) if state.contact else (Event.CONTACT,)
        return (Event.TOUCHDOWN,) if state.contact else ()

    def _resync_rear(self, rear: Contact) -> None:
        """Take a rear Contact from another leg than before (a relay around an absent
        leg), or a count that went down (a restarted rear leg), as the new baseline."""
        self.rear_from = (rear.segment, rear.side)
        self.rear_count_seen = rear.contact_count

    # -- rejoin ----------------------------------------------------------------------
    def rebuild(self, state: LegState, inputs: NeighbourInputs) -> None:
        """A fresh automaton of a restarted leg made to agree with what it observes at
        its first tick (module docstring, "Rejoin"); ``step`` then runs that tick."""
        tick = _Tick(state, inputs, ())
        rear = inputs.rear
        if rear is not None:
            self._resync_rear(rear)
        partner = inputs.partner
        self.partner_was_in_stance = partner is None or bool(partner.in_mode_4)
        self.partner_absent = partner is None
        self.on_rejoin()
        self.propulsion_distance = self._inherited_delta(tick)
        self.announced = False
        self.ticks_in_mode = self.fore_wait_ticks = 0
        if state.contact:
            self.mode = Mode.STANCE
            self.stance.reset()
        else:
            self._rebuild_in_the_air(tick)

    def _rebuild_in_the_air(self, tick: _Tick) -> None:
        """Middle and end legs: approach the fore leg's contact point, or wait at P_up
        while the fore leg swings."""
        fore = tick.inputs.fore
        if fore is not None and fore.mode == Mode.STANCE and np.all(np.isfinite(fore.contact_point)):
            self.mode = Mode.APPROACHING
            self.approach.reset()
            self._update(tick)
        else:
            self.mode = Mode.MIDAIR

    def on_rejoin(self) -> None:
        """Restart the departure counts of the In-Mode-4 tie-break (a rejoining leg and
        its partner both do: neither knows the other's counts)."""
        self.leave_count = self.partner_leave_count = 0
        self.both_ready_ticks = 0

    def _relayed(self, fore: ForeLegPosition, state: LegState, steps: int, offset: bool) -> np.ndarray:
        """A fore point from another leg than leg i-1 (a relay around an absent leg) in
        the frame of the leg just in front of this one: the other first leg's mirrored,
        then carried ``steps`` segments back with this leg's own phi_i / psi_i -- through
        eq. (2), 2R further back per segment, with ``offset``, else eq. (2) without it."""
        p = np.array(fore.contact_point, dtype=float)
        if fore.side is not self.side:
            p[0] = -p[0]                          # C^R -> C^L (and back): x flips, y and z stay
        robot = self.cfg.robot
        yaw, pitch = state.intersegment_yaw, state.intersegment_pitch
        for _ in range(steps):
            if offset:
                p = modes.new_contact_point(p, yaw, pitch, self.side, robot.half_width_m,
                                            robot.joint_offset_m, self.gait.relay_offset_radius_m)
            else:
                p = fore_to_leg(p, yaw, pitch, self.side, robot.half_width_m, robot.joint_offset_m)
        return p

    def _exit_condition(self, t: _Tick) -> bool:
        """What lets this leg leave mode 4: its exit trigger, and the fore point in reach.
        Ours (rest_when_stopped): never while Delta_i is 0 -- a stopped body takes no new
        step (docs/paper-notes.md, "Stop")."""
        if _at_rest(self):
            return False
        return self._exit_trigger(t) and self._fore_ready(t)

    def _exit_trigger(self, t: _Tick) -> bool:
        """A pending rear Contact (Fig. 7, first and middle legs)."""
        return Event.CONTACT in t.events

    def _fore_ready(self, t: _Tick) -> bool:
        """Paper: always (Fig. 7 leaves on the rear Contact and waits at P_up).

        Ours (lift_when_fore_ready, legs 2..N): the fore leg's contact point is already in
        reach (the 2 -> 3 guard holds), so the leg will not hang at P_up
        (docs/paper-notes.md); with fore_ready_timeout, also once the leg has waited
        gait.fore_ready_timeout_s for it with its exit trigger due (a body that cannot
        advance never brings it in reach)."""
        if not self.lift_when_fore_ready:
            return True
        return self._fore_wait_over() or _fore_tip_in_area1(self, t)

    def _fore_wait_over(self) -> bool:
        """fore_ready_timeout: the leg has waited gait.fore_ready_timeout_s for the fore
        point with its exit trigger due."""
        return self.fore_ready_timeout and \
            self.fore_wait_ticks * self.cfg.sim.control_dt_s >= self.gait.fore_ready_timeout_s

    def _count_partner_departures(self, partner: InMode4 | None) -> None:
        if partner is None:
            self.partner_absent = True
            return
        if self.partner_absent:                   # back after an absence: restart the counts
            self.partner_absent = False
            self.on_rejoin()
            self.partner_was_in_stance = bool(partner.in_mode_4)
            return
        if self.partner_was_in_stance and not partner.in_mode_4:
            self.partner_leave_count += 1
        self.partner_was_in_stance = bool(partner.in_mode_4)

    # -- the step --------------------------------------------------------------------
    def step(self, state: LegState, inputs: NeighbourInputs) -> TickResult:
        """One control sample: at most one transition, then the mode's actions."""
        tick = _Tick(state, inputs, self._events(state, inputs))
        self._count_partner_departures(inputs.partner)
        if self.relay_every_tick:           # ours: Delta_i := Delta_(i-1) every tick, not at touchdown only
            self.propulsion_distance = self._inherited_delta(tick)
        partner = inputs.partner
        self.both_ready_ticks = self.both_ready_ticks + 1 if (
            self.announced and partner is not None and partner.ready_to_leave) else 0
        fired = self._fire(tick)
        out_events = list(fired.out_events) if fired else []
        desired = self._mode_action(tick, out_events)
        ready = self.mode is Mode.STANCE and self._exit_condition(tick)
        self.announced = ready
        # The wait for the fore point counts while the exit is due and the leg is not ready.
        # With fore_ready_latch a wait that is over stays over until the leg leaves stance
        # or its trigger drops; without it the wait restarts in the tick it ended, with the
        # readiness it gave, so an end leg, whose 4 -> 1 guard asks again in the next tick,
        # never leaves on it (docs/paper-notes.md, "Fore-ready latch").
        over = self.fore_ready_latch and self._fore_wait_over()
        waiting = self.mode is Mode.STANCE and self._exit_trigger(tick) and (not ready or over)
        self.fore_wait_ticks = self.fore_wait_ticks + 1 if waiting else 0
        self.ticks_in_mode = 0 if fired else self.ticks_in_mode + 1
        return TickResult(
            mode=self.mode, desired_tip=desired, fired=fired, out_events=tuple(out_events),
            fore_position=ForeLegPosition(
                tick=state.tick, segment=self.segment, side=self.side, mode=int(self.mode),
                tip_position=np.array(state.tip_position, dtype=float),
                contact_point=np.array(state.tip_position if self.mode is Mode.STANCE else NAN3, dtype=float),
                propulsion_distance=(self.propulsion_distance if self.relay_distance is None
                                     else self.relay_distance),
                heading_reference=self._heading_reference(),
                speed_propulsion_distance=self.speed_distance),
            contact=Contact(tick=state.tick, segment=self.segment, side=self.side,
                            contact_count=self.contact_count),
            in_mode_4=InMode4(tick=state.tick, segment=self.segment, side=self.side,
                              in_mode_4=self.mode is Mode.STANCE, ready_to_leave=ready),
            at_rest=self.mode is Mode.STANCE and _at_rest(self))

    def _fire(self, tick: _Tick) -> Transition | None:
        candidates = [tr for tr in self.TRANSITIONS if tr.source is self.mode]
        # Transitions with an input event have priority over guard-only ones (IV).
        for tr in sorted(candidates, key=lambda tr: tr.in_event is None):
            if tr.enabled(self, tick):
                self.mode = tr.target
                if tr.target is Mode.APPROACHING:
                    self.approach.reset()
                if tr.source is Mode.STANCE:
                    self.leave_count += 1
                for event in tr.out_events:
                    _OUTPUT_ACTIONS[event](self, tick)
                return tr
        return None

    def _inherited_delta(self, tick: _Tick) -> float:
        """Delta_i := Delta_(i-1) (V.B).  Ours (asymmetry_decay < 1, every-tick relay): the
        fore leg's asymmetry about the speed part, times the decay.  Ours (faults): behind
        an absent first leg the fore message is the other first leg's, and its asymmetry
        is mirrored too (the steering lever of V.B turns the body by the difference of
        the two sides): the absent leg's Delta_1 as long as the two sides lie symmetric
        about the speed part -- always in the open loop, and for the tracker unless its
        min_propulsion_m / max_propulsion_m clamp one side."""
        fore = tick.inputs.fore
        if fore is None:
            return self.propulsion_distance
        speed = fore.speed_propulsion_distance
        self.speed_distance = speed
        mirrored = fore.side is not self.side
        if not math.isfinite(speed) or (self.asymmetry_decay == 1.0 and not mirrored):
            return fore.propulsion_distance
        sign = -1.0 if mirrored else 1.0
        return max(0.0, speed + sign * self.asymmetry_decay * (fore.propulsion_distance - speed))

    def _heading_reference(self) -> float:
        """psi* for the ForeLegPosition message: NaN but for tracking first legs."""
        return math.nan

    def _mode_action(self, tick: _Tick, out_events: list) -> np.ndarray:
        state = tick.state
        if self.mode in (Mode.LEAVING, Mode.MIDAIR):
            if self.mode is Mode.MIDAIR and tick.inputs.fore is not None:
                self.fore_seen = tick.inputs.fore.tip_position     # Get(P_{i-1})
                out_events.append(Event.GET)
            return self.midair
        if self.mode is Mode.APPROACHING:
            self._update(tick)
            out_events.append(Event.UPDATE)
            if self.rest_landing_below and _at_rest(self):
                # ours (rest_landing: below): at rest a leg in the air puts its tip down
                # where it is, not at P_new_i -- a swing across A_i whips the trunk
                if self.rest_landing is None:
                    self.rest_landing = self._below_tip(state)
                self.p_new = self.rest_landing.copy()
            else:
                self.rest_landing = None
            return self.approach.point(state, self.p_new)
        out_events.append(Event.IN_MODE_4)
        if _at_rest(self):
            # ours (rest_when_stopped): at rest the tip is held where it came to rest --
            # eq. (5) with Delta = 0 follows the measured tip and holds nothing
            hold = self.gait.steering.rest_hold
            if self.rest_point is None:
                self.rest_point = np.array(state.tip_position, dtype=float)
                if hold == "ground":    # kept in odom: the tip stays over the same ground spot
                    self.rest_point = trunk_to_world(self._leg_to_trunk(self.rest_point), state.trunk_position,
                                                     state.trunk_orientation)
            if hold == "tip":
                return self.rest_point.copy()
            desired = np.array(self.stance.point(state, 0.0, tick.inputs.partner), dtype=float)
            point = self.rest_point
            if hold == "ground":
                point = self._trunk_to_leg(world_to_trunk(point, state.trunk_position, state.trunk_orientation))
            desired[:2] = point[:2]
            return desired
        self.rest_point = None
        return self.stance.point(state, self.propulsion_distance, tick.inputs.partner)

    def _update(self, tick: _Tick) -> None:
        """Update(P_new_i): eq. (2) from the fore leg's contact point (middle/end legs)."""
        fore = tick.inputs.fore
        if fore is None or fore.mode != Mode.STANCE:
            return                      # keep the last P_new_i
        robot = self.cfg.robot
        point = fore.contact_point
        if fore.segment != self.segment - 1 or fore.side is not self.side:
            point = self._relayed(fore, tick.state, steps=self.segment - fore.segment - 1, offset=True)
        p_new = modes.new_contact_point(
            point, tick.state.intersegment_yaw, tick.state.intersegment_pitch,
            self.side, robot.half_width_m, robot.joint_offset_m, self.gait.relay_offset_radius_m)
        self.p_new = clamp_to_area(self.cfg, p_new)   # contact is permitted in A_i only

    def _below_tip(self, state: LegState) -> np.ndarray:
        """Ours (rest_landing: below): the tip's own footprint (x, y) at P_new_i's depth,
        clamped into A_i -- where a leg in the air lands at rest."""
        point = np.array(self.p_new, dtype=float)
        point[:2] = state.tip_position[:2]
        return clamp_to_area(self.cfg, point)

    def _leg_to_trunk(self, p: np.ndarray) -> np.ndarray:
        return matvec(leg_axes(self.side), p) + leg_origin(self.side, self.cfg.robot.half_width_m)

    def _trunk_to_leg(self, p: np.ndarray) -> np.ndarray:
        return matvec_t(leg_axes(self.side), p - leg_origin(self.side, self.cfg.robot.half_width_m))

    def _approach_height(self) -> float:
        """How far above P_new_i mode 3 aims until the tip is over it.  Paper: 0 (straight
        at it).  Ours (approach_from_above): gait.landing.approach_height_m."""
        return self.gait.landing.approach_height_m

    def _allocate(self, tick: _Tick) -> None:
        raise NotImplementedError

    def _reach(self, tick: _Tick) -> None:
        raise NotImplementedError

    def _first_point_in_leg(self, state: LegState) -> np.ndarray:
        raise NotImplementedError

    @classmethod
    def transition_table(cls) -> list[str]:
        """Human-readable transitions, e.g. for docs and tests."""
        return [f"{int(t.source)} -> {int(t.target)}: {t.label}" for t in cls.TRANSITIONS]


# ----------------------------------------------------------------------------- output events

def _landed(a: LegAutomaton, t: _Tick) -> None:
    """Contact: count the landing (the fore leg sees it) and start a new stance phase."""
    a.contact_count += 1
    a.stance.reset()
    a.rest_point = None
    a.rest_landing = None


def _inherit_delta(a: LegAutomaton, t: _Tick) -> None:
    """Delta_i := Delta_{i-1} (V.B; first legs: the operator's Delta_1)."""
    a.propulsion_distance = a._inherited_delta(t)


def _consume_contact(a: LegAutomaton, t: _Tick) -> None:
    """The rear Contact that let the leg leave is used up."""
    if t.inputs.rear is not None:
        a.rear_count_seen = t.inputs.rear.contact_count


#: What each output event of a transition does (eq. (6) "/outEvent; ...").
_OUTPUT_ACTIONS: dict[Event, Callable[[LegAutomaton, _Tick], None]] = {
    Event.CONTACT: _landed,
    Event.INHERIT_DELTA: _inherit_delta,
    Event.CONSUME_CONTACT: _consume_contact,
    Event.ALLOCATE: lambda a, t: a._allocate(t),      # first legs: produce P_new_1
    Event.REACH: lambda a, t: a._reach(t),            # first legs entering mode 3
    Event.UPDATE: lambda a, t: a._update(t),          # entering mode 3: Update(P_new_i)
}


_T = Transition
_MIDDLE = (
    _T(Mode.LEAVING, Mode.MIDAIR, None, _reached_midair, (), "[tip at P_up]"),
    _T(Mode.MIDAIR, Mode.APPROACHING, None, _fore_tip_in_area1_or_waited, (Event.UPDATE,),
       "[P_(i-1) in Area 1]/Update(P_new_i)"),
    _T(Mode.APPROACHING, Mode.STANCE, Event.TOUCHDOWN, _always, (Event.INHERIT_DELTA, Event.CONTACT),
       "Touchdown/Delta_i := Delta_(i-1); Contact"),
    _T(Mode.STANCE, Mode.LEAVING, Event.CONTACT, _may_leave, (Event.CONSUME_CONTACT,),
       "Contact[In Mode 4 of the coupled leg]"),
)


class MiddleLegAutomaton(LegAutomaton):
    """Fig. 7, middle leg (i != 1, N)."""
    role = Role.MIDDLE
    TRANSITIONS = _MIDDLE


class EndLegAutomaton(LegAutomaton):
    """Fig. 7, end leg (i = N): leaves the contact point when its tip crosses the End line."""
    role = Role.END
    TRANSITIONS = (
        _MIDDLE[0], _MIDDLE[1], _MIDDLE[2],
        _T(Mode.STANCE, Mode.LEAVING, None, _end_line_and_may_leave, (),
           "[tip behind End line, In Mode 4 of the coupled leg]"),
    )

    def _exit_trigger(self, t: _Tick) -> bool:
        return modes.crossed_end_line(t.state.tip_position, self.side, self.gait.end_line_x_m)


class FirstLegAutomaton(LegAutomaton):
    """Fig. 7, first leg (i = 1): makes its own new contact point P_new_1 (section V)."""
    role = Role.FIRST
    heading_reference: float | None = None     # desired moving direction in odom [rad]
    steering_sequence: int | None = None
    TRANSITIONS = (
        _MIDDLE[0],
        _T(Mode.MIDAIR, Mode.APPROACHING, None, _new_point_in_area, (Event.REACH,),
           "[P_new_1 in A_1]"),
        _T(Mode.APPROACHING, Mode.STANCE, Event.TOUCHDOWN, _always, (Event.INHERIT_DELTA, Event.CONTACT),
           "Touchdown/Delta_1 := operator's Delta_1; Contact"),
        _T(Mode.STANCE, Mode.LEAVING, Event.CONTACT, _may_leave, (Event.CONSUME_CONTACT, Event.ALLOCATE),
           "Contact[In Mode 4 of the coupled leg]/Allocate(P_new_1)"),
    )

    def __init__(self, cfg, segment: int, side: Side):
        super().__init__(cfg, segment, side)
        self.heading_hold = Mechanism.HEADING_HOLD in self.mechanisms
        self.point_heading_hold = Mechanism.POINT_HEADING_HOLD in self.mechanisms
        self.symmetric_relay = Mechanism.SYMMETRIC_RELAY in self.mechanisms
        self.tracker = (HeadingTracker(TrackerGains.of(self.gait), cfg.sim.control_dt_s)
                        if Mechanism.HEADING_TRACKING in self.mechanisms else None)
        self.tracked_delta: float | None = None      # this tick's Delta_1 of the tracker

    def _rebuild_in_the_air(self, tick: _Tick) -> None:
        """A first leg in the air allocates a new P_new_1 and waits for it (mode 2)."""
        self._allocate(tick)
        self.mode = Mode.MIDAIR

    def _inherited_delta(self, tick: _Tick) -> float:
        """Delta_1 of this side from the operator (V.B).  Ours (heading_tracking): the
        tracker's Delta_1 of this tick.  Ours (heading_hold): walking forward, shifted by
        the heading error (see _heading_delta)."""
        steering = tick.inputs.steering
        if steering is None:
            return self.propulsion_distance
        if self.tracked_delta is not None:
            return self.tracked_delta
        delta = steering.propulsion_distance(self.side)
        if steering.command is Command.FORWARD and self.heading_hold:
            delta = self._heading_delta(delta, tick.state)
        return delta

    def _heading_delta(self, delta: float, state: LegState) -> float:
        """Hold the heading of the last operator command with V.B's own turning lever.

        Reading (docs/paper-notes.md, "Heading"): "forward" means the desired moving
        direction the operator last set; a head that has yawed off it gets the stroke
        speeds of a turn back toward it, Delta_1 -/+ gain * error on the left / right
        (error > 0: the reference lies to the left), kept within
        [turn_slow_m, turn_fast_m].  The error is the head's own attitude against its
        own odometry, so no node needs more than its own state.
        """
        prop = self.gait.propulsion
        sign = -1.0 if self.side is Side.LEFT else 1.0
        shifted = delta + sign * prop.heading_gain_m_per_rad * self._heading_error(state)
        return min(prop.turn_fast_m, max(prop.turn_slow_m, shifted))

    def step(self, state: LegState, inputs: NeighbourInputs) -> TickResult:
        self._track_reference_heading(state, inputs.steering)
        steering = inputs.steering
        if steering is not None:
            if self.tracker is not None:    # ours: psi* and Delta_1 every tick (core/steering.py)
                left, right = self.tracker.step(steering.sequence, yaw_of(state.trunk_orientation),
                                                steering.speed_propulsion_distance, steering.turn_rate)
                self.tracked_delta = left if self.side is Side.LEFT else right
                self.propulsion_distance = self.tracked_delta
            self.speed_distance = steering.speed_propulsion_distance
            if self.symmetric_relay:        # ours: the rear legs get the speed part only
                self.relay_distance = steering.speed_propulsion_distance
        return super().step(state, inputs)

    def _heading_reference(self) -> float:
        if self.tracker is None or self.tracker.reference is None:
            return math.nan
        return self.tracker.reference

    def _track_reference_heading(self, state: LegState, steering: SteeringCommand | None) -> None:
        """The desired moving direction (V.A) in odom: latched at every new operator command,
        then kept (forward) or turned at gait.allocation.turn_rate_rad_per_s (left, right)."""
        if steering is None:
            return
        if steering.sequence != self.steering_sequence or self.heading_reference is None:
            self.steering_sequence = steering.sequence
            self.heading_reference = yaw_of(state.trunk_orientation)
        rate = self.gait.allocation.turn_rate_rad_per_s * self.cfg.sim.control_dt_s
        if steering.allocation is AllocationMode.LEFT:
            self.heading_reference += rate
        elif steering.allocation is AllocationMode.RIGHT:
            self.heading_reference -= rate

    def _heading_error(self, state: LegState) -> float:
        """Reference minus own heading, limited to the turn angle of Table II's Y_out.

        Reading (docs/paper-notes.md, "Heading"): with soft yaw springs the head yaws each
        time one of its legs swings; a point placed straight ahead of a yawed head makes
        the heading a random walk, so the allocation turns the point pair toward the
        desired moving direction, from the head's own attitude sensing.
        """
        if self.heading_reference is None:
            return 0.0
        limit = turn_angle(self.cfg)
        error = wrap_angle(self.heading_reference - yaw_of(state.trunk_orientation))
        return min(limit, max(-limit, error))

    def _allocate(self, tick: _Tick) -> None:
        """P_new_1 (Fig. 9/10) in C_1 now, stored in odom so it stays put on the ground."""
        steering = tick.inputs.steering
        mode = steering.allocation if steering is not None else AllocationMode.FORWARD
        rotation = self._heading_error(tick.state) if self.point_heading_hold else None   # ours
        p_leg = new_first_contact_point(self.cfg, self.side, mode, tick.state.probe_depths, rotation)
        # The point stays on the sensed terrain, also below A_1's depth range (a step
        # down, a raised or pitched head): the 2 -> 3 guard checks its footprint only, and
        # a point lifted into A_1 would leave the tip hovering above lower ground
        # (docs/paper-notes.md, "P_new_1 in A_1").
        self.p_new = p_leg
        self.p_new_odom = trunk_to_world(self._leg_to_trunk(p_leg), tick.state.trunk_position,
                                         tick.state.trunk_orientation)

    def _reach(self, tick: _Tick) -> None:
        """P_new_1's footprint pulled into A_1's (plus the tip radius), its depth kept: a
        no-op for a point the guard saw enter A_1; after the reach timeout (ours), the
        nearest reachable point for a head that could not advance to it."""
        p = self._first_point_in_leg(tick.state)
        pulled = p.copy()
        pulled[:2] = np.clip(p[:2], *self._footprint_bounds())
        if not np.array_equal(pulled, p):
            self.p_new = pulled
            self.p_new_odom = trunk_to_world(self._leg_to_trunk(pulled), tick.state.trunk_position,
                                             tick.state.trunk_orientation)

    def _first_point_in_leg(self, state: LegState) -> np.ndarray:
        p_trunk = world_to_trunk(self.p_new_odom, state.trunk_position, state.trunk_orientation)
        return self._trunk_to_leg(p_trunk)

    def _update(self, tick: _Tick) -> None:
        if self.p_new_odom is not None:
            self.p_new = self._first_point_in_leg(tick.state)

    def _below_tip(self, state: LegState) -> np.ndarray:
        """Ours (rest_landing: below): the tip's footprint pulled into A_1's, at P_new_1's
        depth (the sensed terrain's, not clamped into A_1: see _reach)."""
        point = np.array(self.p_new, dtype=float)
        point[:2] = np.clip(state.tip_position[:2], *self._footprint_bounds())
        return point

    def _approach_height(self) -> float:
        """Paper (a reading of Fig. 10): P_new_1 is approached from H above (Table II)."""
        return self.gait.allocation.obstacle_clearance_m

    def _footprint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """A_1's (x, y) range widened by the tip radius: where P_new_1 counts as in A_1."""
        margin = self.cfg.robot.tip.radius_m
        return (np.asarray(self.area.lower[:2]) - margin, np.asarray(self.area.upper[:2]) + margin)


def make_automaton(cfg, segment: int, side: Side) -> LegAutomaton:
    """The automaton of the leg's role (first, middle or end)."""
    role = role_of(segment, cfg.robot.segments)
    cls = {Role.FIRST: FirstLegAutomaton, Role.MIDDLE: MiddleLegAutomaton, Role.END: EndLegAutomaton}[role]
    return cls(cfg, segment, side)
