"""The Mealy automata of Fig. 7, transition by transition (first, middle, end legs).

Every test builds LegState / NeighbourInputs by hand and steps one automaton (or the two
of one segment, exchanging their In-Mode-4 messages with one tick of delay, as the
lockstep loop does).  The configuration is the tests' own (``CFG`` below): the paper's
values with the mechanisms under test switched on here, so retuning the shipped file
changes no test; a test about another setting says so with ``replace_flat``.  Pinned here, with the readings
automaton.py documents:

* 4 -> 1 only on a rear ``Contact`` (the landing counter grew), after a one-tick announce
  (``ready_to_leave``), with the coupled leg in stance; ties go to the leg that left
  stance fewer times, then to the priority side (left on odd segments); an event whose
  guard is false stays pending; with ``lift_when_fore_ready`` the fore contact point must
  be in reach too;
* 1 -> 2 at P_up; in 2 ``Get(P_{i-1})``; 2 -> 3 once the fore leg is in stance and its tip
  has passed A_i's front face, with ``Update(P_new_i)`` of eq. (2);
* 3 -> 4 on touchdown, Delta_i := Delta_{i-1} and the ``Contact`` counter + 1;
* the end leg leaves at the End line, the first leg allocates P_new_1 at 4 -> 1 and goes
  2 -> 3 when P_new_1 has entered A_1, Delta_1 from the operator at touchdown;
* output messages and events; the literal In-Mode-4 guard lets both legs of a segment
  swing together (why it is not the default).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fcp_gait_ros.core import allocation, modes
from fcp_gait_ros.core.automaton import (
    EndLegAutomaton,
    Event,
    FirstLegAutomaton,
    LegAutomaton,
    MiddleLegAutomaton,
    Mode,
    NeighbourInputs,
    Role,
    Transition,
    has_priority,
    make_automaton,
    role_of,
)
from fcp_gait_ros.core.config import flatten, load_config, paper_overlay_path, replace_flat
from fcp_gait_ros.core.control_area import control_area
from fcp_gait_ros.core.controller import LegController
from fcp_gait_ros.core.frames import Side, backward_sign
from fcp_gait_ros.core.mechanisms import (
    SWITCHES,
    BraceAtTarget,
    HoldSupport,
    LoadSharing,
    Mechanism,
    SingleStanceHold,
    mechanisms_of,
    stance_law,
)
from fcp_gait_ros.core.messages import NAN3, AllocationMode, Command, Contact, ForeLegPosition, InMode4, LegState

#: The paper (config/paper.yaml over the schema's file: Table II's values, every mechanism
#: off) ...
PAPER = load_config(overlays=[paper_overlay_path()])
#: ... with the mechanisms most tests here are about switched on, and none else: lift only
#: when the fore point is in reach (no timeout), legs 2..N approach from above, stance =
#: eq. (5) + single-stance hold + brace at target + hold support (no load sharing).
MECHANISMS = {
    "gait.lift_when_fore_ready": True,
    "gait.fore_ready_timeout_s": 0.0,
    "gait.allocation.reach_timeout_s": 0.0,
    "gait.landing.approach_height_m": 0.02,
    "gait.stance.hold_support": True,
    "gait.stance.brace_at_target": True,
    "gait.stance.propel_in_single_stance": False,
    "gait.stance.load_gain_m": 0.0,
    "gait.in_mode_4_guard": "partner_in_stance",
}
CFG = replace_flat(PAPER, MECHANISMS)
N = CFG.robot.segments
GAIT = CFG.gait
W, L = CFG.robot.half_width_m, CFG.robot.joint_offset_m
DEPTH = GAIT.control_area.lz_m / 2.0          # ground depth under a level trunk
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def leg_state(segment, side, tip, contact=True, tick=0, yaw=0.0, trunk_x=0.0, probe=None):
    return LegState(tick=tick, segment=segment, side=side, joint_angles=np.zeros(3),
                    joint_velocities=np.zeros(3), tip_position=np.asarray(tip, dtype=float),
                    contact=contact, normal_force=10.0 if contact else 0.0,
                    intersegment_yaw=yaw, intersegment_pitch=0.0,
                    trunk_position=np.array([trunk_x, 0.0, DEPTH]), trunk_orientation=IDENTITY,
                    probe_depths=np.full(3, DEPTH) if probe is None else probe)


def back(side, x_back, y=None, z=DEPTH):
    """A point of C_i^s given by how far behind the leg origin it is."""
    return np.array([backward_sign(side) * x_back, GAIT.target_y_m if y is None else y, z])


def fore_msg(segment, side, x_back, mode=Mode.STANCE, delta=0.011):
    tip = back(side, x_back)
    return ForeLegPosition(tick=0, segment=segment - 1, side=side, mode=int(mode), tip_position=tip,
                           contact_point=tip.copy() if mode == Mode.STANCE else NAN3.copy(),
                           propulsion_distance=delta)


def rear_msg(segment, side, count):
    return Contact(tick=0, segment=segment + 1, side=side, contact_count=count)


def partner_msg(segment, side, in_mode_4=True, ready=False):
    return InMode4(tick=0, segment=segment, side=side.other, in_mode_4=in_mode_4, ready_to_leave=ready)


#: fore tip positions (x behind the fore leg's origin) in and out of reach of leg i:
#: mapped into C_i they lie 2L further forward, A_i's front face is at -L_x/2.
IN_REACH = 2 * L - GAIT.control_area.lx_m / 2.0 + 0.05
OUT_OF_REACH = 2 * L - GAIT.control_area.lx_m / 2.0 - CFG.robot.tip.radius_m - 0.05


def middle_inputs(segment, side, rear=0, partner_in=True, partner_ready=False, fore_x=IN_REACH,
                  fore_mode=Mode.STANCE, delta=0.011):
    return NeighbourInputs(fore=fore_msg(segment, side, fore_x, fore_mode, delta),
                           rear=rear_msg(segment, side, rear),
                           partner=partner_msg(segment, side, partner_in, partner_ready))


def stance_tip(side):
    return back(side, 0.1)


# ----------------------------------------------------------------------------- tables

def _table(cls):
    return [(int(t.source), int(t.target), t.in_event, t.out_events) for t in cls.TRANSITIONS]


def test_transition_tables_of_fig_7():
    assert _table(MiddleLegAutomaton) == [
        (1, 2, None, ()),
        (2, 3, None, (Event.UPDATE,)),
        (3, 4, Event.TOUCHDOWN, (Event.INHERIT_DELTA, Event.CONTACT)),
        (4, 1, Event.CONTACT, (Event.CONSUME_CONTACT,)),
    ]
    assert _table(EndLegAutomaton) == [
        (1, 2, None, ()),
        (2, 3, None, (Event.UPDATE,)),
        (3, 4, Event.TOUCHDOWN, (Event.INHERIT_DELTA, Event.CONTACT)),
        (4, 1, None, ()),                                     # End line: no rear leg, no event
    ]
    assert _table(FirstLegAutomaton) == [
        (1, 2, None, ()),
        (2, 3, None, (Event.REACH,)),                         # P_new_1 is its own, no Update
        (3, 4, Event.TOUCHDOWN, (Event.INHERIT_DELTA, Event.CONTACT)),
        (4, 1, Event.CONTACT, (Event.CONSUME_CONTACT, Event.ALLOCATE)),
    ]
    for cls in (MiddleLegAutomaton, EndLegAutomaton, FirstLegAutomaton):
        assert len(cls.transition_table()) == 4


def test_roles_and_priority():
    assert [role_of(i, 5) for i in (1, 2, 4, 5)] == [Role.FIRST, Role.MIDDLE, Role.MIDDLE, Role.END]
    with pytest.raises(ValueError):
        role_of(0, 5)
    assert isinstance(make_automaton(CFG, 1, Side.LEFT), FirstLegAutomaton)
    assert isinstance(make_automaton(CFG, N, Side.RIGHT), EndLegAutomaton)
    assert isinstance(make_automaton(CFG, 2, Side.RIGHT), MiddleLegAutomaton)
    assert has_priority(1, Side.LEFT) and has_priority(2, Side.RIGHT)
    assert not has_priority(1, Side.RIGHT) and not has_priority(4, Side.LEFT)


def test_event_driven_transitions_are_tried_before_guard_only_ones():
    class Both(MiddleLegAutomaton):
        TRANSITIONS = (
            Transition(Mode.STANCE, Mode.MIDAIR, None, lambda a, t: True, (), "guard only"),
            Transition(Mode.STANCE, Mode.LEAVING, Event.CONTACT, lambda a, t: True, (), "event"),
        )
    a = Both(CFG, 3, Side.LEFT)
    r = a.step(leg_state(3, Side.LEFT, stance_tip(Side.LEFT)), middle_inputs(3, Side.LEFT, rear=1))
    assert r.fired.label == "event" and r.mode is Mode.LEAVING
    b = Both(CFG, 3, Side.LEFT)
    r = b.step(leg_state(3, Side.LEFT, stance_tip(Side.LEFT)), middle_inputs(3, Side.LEFT, rear=0))
    assert r.fired.label == "guard only" and r.mode is Mode.MIDAIR


# ----------------------------------------------------------------------------- 4 -> 1

@pytest.mark.parametrize("side", list(Side))
def test_middle_leg_leaves_on_rear_contact_after_announcing(side):
    seg = 4
    a = MiddleLegAutomaton(CFG, seg, side)
    tip = stance_tip(side)
    r = a.step(leg_state(seg, side, tip, tick=0), middle_inputs(seg, side, rear=0))
    assert r.mode is Mode.STANCE and r.fired is None and Event.IN_MODE_4 in r.out_events
    assert r.in_mode_4.in_mode_4 and not r.in_mode_4.ready_to_leave
    # the rear leg landed: Contact.  First tick: announce only.
    r = a.step(leg_state(seg, side, tip, tick=1), middle_inputs(seg, side, rear=1))
    assert r.mode is Mode.STANCE and r.fired is None and r.in_mode_4.ready_to_leave
    # next tick, partner in stance and not announcing: leave
    r = a.step(leg_state(seg, side, tip, tick=2), middle_inputs(seg, side, rear=1))
    assert r.mode is Mode.LEAVING and (int(r.fired.source), int(r.fired.target)) == (4, 1)
    assert Event.CONSUME_CONTACT in r.out_events and a.rear_count_seen == 1
    assert not r.in_mode_4.in_mode_4 and not r.in_mode_4.ready_to_leave
    assert np.allclose(r.desired_tip, modes.midair_point(GAIT, side))
    assert np.all(np.isnan(r.fore_position.contact_point))          # not a contact point any more
    assert r.contact.contact_count == 0                             # leaving is not landing


def test_no_contact_no_departure_and_a_contact_counts_once():
    side, seg = Side.RIGHT, 5
    a = MiddleLegAutomaton(CFG, seg, side)
    tip = stance_tip(side)
    for k in range(30):                                   # rear count unchanged: stays
        r = a.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=0))
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave
    a.step(leg_state(seg, side, tip, tick=30), middle_inputs(seg, side, rear=1))
    assert a.step(leg_state(seg, side, tip, tick=31), middle_inputs(seg, side, rear=1)).mode is Mode.LEAVING
    # back in stance (by hand) with the same rear count: that Contact was consumed
    a.mode = Mode.STANCE
    for k in range(32, 40):
        r = a.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=1))
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave


def test_contact_stays_pending_while_the_partner_swings():
    side, seg = Side.LEFT, 6
    a = MiddleLegAutomaton(CFG, seg, side)
    tip = stance_tip(side)
    for k in range(20):                                   # partner in the air: announce, wait
        r = a.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=1, partner_in=False))
        assert r.mode is Mode.STANCE and r.in_mode_4.ready_to_leave
    r = a.step(leg_state(seg, side, tip, tick=20), middle_inputs(seg, side, rear=1, partner_in=True))
    assert r.mode is Mode.LEAVING                         # the pending event fires


def test_contact_stays_pending_until_the_fore_point_is_in_reach():
    """gait.lift_when_fore_ready (on in CFG): no announce while the fore point is out of reach."""
    side, seg = Side.RIGHT, 3
    a = MiddleLegAutomaton(CFG, seg, side)
    tip = stance_tip(side)
    for k in range(10):
        r = a.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=1, fore_x=OUT_OF_REACH))
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave
    for k in range(10, 15):     # the fore leg swings: no contact point, still pending
        r = a.step(leg_state(seg, side, tip, tick=k),
                   middle_inputs(seg, side, rear=1, fore_x=IN_REACH, fore_mode=Mode.MIDAIR))
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave
    r = a.step(leg_state(seg, side, tip, tick=15), middle_inputs(seg, side, rear=1, fore_x=IN_REACH))
    assert r.mode is Mode.STANCE and r.in_mode_4.ready_to_leave
    r = a.step(leg_state(seg, side, tip, tick=16), middle_inputs(seg, side, rear=1, fore_x=IN_REACH))
    assert r.mode is Mode.LEAVING
    # the paper's Fig. 7 (lift_when_fore_ready false): the fore point does not matter
    b = MiddleLegAutomaton(replace_flat(CFG, {"gait.lift_when_fore_ready": False}), seg, side)
    b.step(leg_state(seg, side, tip, tick=0), middle_inputs(seg, side, rear=1, fore_x=OUT_OF_REACH))
    assert b.step(leg_state(seg, side, tip, tick=1),
                  middle_inputs(seg, side, rear=1, fore_x=OUT_OF_REACH)).mode is Mode.LEAVING


def test_fore_ready_timeout_lifts_a_leg_whose_fore_point_stays_out_of_reach():
    """gait.fore_ready_timeout_s: a leg whose rear Contact is pending but whose fore point
    stays out of reach (a body that cannot advance) leaves after waiting that long, as
    Fig. 7 has it; 0 (CFG) waits for ever."""
    side, seg, timeout = Side.LEFT, 3, 0.5
    wait_ticks = round(timeout / CFG.sim.control_dt_s)
    cfg = replace_flat(CFG, {"gait.fore_ready_timeout_s": timeout})
    a, b = MiddleLegAutomaton(cfg, seg, side), MiddleLegAutomaton(CFG, seg, side)
    tip = stance_tip(side)
    modes_a, modes_b = [], []
    for k in range(3 * wait_ticks):
        inputs = middle_inputs(seg, side, rear=1, fore_x=OUT_OF_REACH)
        modes_a.append(a.step(leg_state(seg, side, tip, tick=k), inputs).mode)
        modes_b.append(b.step(leg_state(seg, side, tip, tick=k), inputs).mode)
    left_at = modes_a.index(Mode.LEAVING)
    assert left_at == wait_ticks + 1                # announce after the wait, leave a tick later
    assert all(m is Mode.STANCE for m in modes_b)
    # the wait counts only while the exit is due: no rear Contact, no count
    c = MiddleLegAutomaton(cfg, seg, side)
    for k in range(3 * wait_ticks):
        c.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=0, fore_x=OUT_OF_REACH))
    r = c.step(leg_state(seg, side, tip, tick=k + 1), middle_inputs(seg, side, rear=1, fore_x=OUT_OF_REACH))
    assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave


def test_midair_timeout_approaches_a_fore_point_that_stays_out_of_area_1():
    """gait.midair_timeout_s: a leg waiting at P_up whose fore leg stands with its point out
    of Area 1 (a stalled body never brings it in) approaches that point after waiting that
    long, clamped into its own A_i; 0 (CFG) waits for ever, and a fore leg that swings is
    waited for whatever the time."""
    side, seg, timeout = Side.RIGHT, 5, 0.5
    wait_ticks = round(timeout / CFG.sim.control_dt_s)
    cfg = replace_flat(CFG, {"gait.midair_timeout_s": timeout})
    p_up = modes.midair_point(GAIT, side)

    def modes_at_p_up(config, fore_mode):
        a = MiddleLegAutomaton(config, seg, side)
        a.mode = Mode.MIDAIR
        return a, [a.step(leg_state(seg, side, p_up, contact=False, tick=k),
                          middle_inputs(seg, side, fore_x=OUT_OF_REACH, fore_mode=fore_mode)).mode
                   for k in range(3 * wait_ticks)]
    a, timed = modes_at_p_up(cfg, Mode.STANCE)
    assert timed.index(Mode.APPROACHING) == wait_ticks
    assert control_area(cfg).contains(a.p_new)           # Update clamps P_new_i into A_i
    assert set(modes_at_p_up(CFG, Mode.STANCE)[1]) == {Mode.MIDAIR}
    assert set(modes_at_p_up(cfg, Mode.APPROACHING)[1]) == {Mode.MIDAIR}
    first = FirstLegAutomaton(cfg, 1, side)
    assert not first.midair_timeout                      # the first legs have the reach timeout


def _run_pair(cfg, segment, ticks, rear_counts, partner_start=(True, True), tips=None):
    """Both legs of a segment, their In-Mode-4 messages crossing with one tick of delay.

    ``rear_counts(k, side)`` is the rear leg's landing count seen at tick k.  A leg that
    has left stance is put back to stance by hand after 5 ticks (a landing without a
    fore leg to follow).  Returns the modes per tick and side."""
    legs = {s: MiddleLegAutomaton(cfg, segment, s) for s in Side}
    last = {s: InMode4(-1, segment, s, True, False) for s in Side}
    history = []
    swing_since = {s: None for s in Side}
    for k in range(ticks):
        out = {}
        for s, a in legs.items():
            inputs = NeighbourInputs(fore=fore_msg(segment, s, IN_REACH), rear=rear_msg(segment, s, rear_counts(k, s)),
                                     partner=last[s.other])
            out[s] = a.step(leg_state(segment, s, stance_tip(s), tick=k), inputs)
        for s, a in legs.items():
            if a.mode is not Mode.STANCE:
                swing_since[s] = k if swing_since[s] is None else swing_since[s]
                if k - swing_since[s] >= 5:
                    a.mode, swing_since[s] = Mode.STANCE, None
        last = {s: out[s].in_mode_4 for s in Side}
        history.append({s: out[s].mode for s in Side})
    return legs, history


def test_simultaneous_contacts_the_priority_leg_goes_first_then_the_other():
    seg = 3                                        # odd: left has priority
    legs, hist = _run_pair(CFG, seg, 40, lambda k, s: 1)
    first_left = next(k for k, h in enumerate(hist) if h[Side.LEFT] is not Mode.STANCE)
    first_right = next(k for k, h in enumerate(hist) if h[Side.RIGHT] is not Mode.STANCE)
    assert first_left < first_right
    assert not any(h[Side.LEFT] is not Mode.STANCE and h[Side.RIGHT] is not Mode.STANCE for h in hist)
    legs, hist = _run_pair(CFG, 4, 40, lambda k, s: 1)            # even: right first
    first_left = next(k for k, h in enumerate(hist) if h[Side.LEFT] is not Mode.STANCE)
    first_right = next(k for k, h in enumerate(hist) if h[Side.RIGHT] is not Mode.STANCE)
    assert first_right < first_left


def test_ties_go_to_the_leg_that_left_fewer_times():
    """Segment 5 (left has priority).  Wave 0: only the left leg's rear leg lands, the left
    leg leaves alone.  Wave 1: both rear legs land in the same tick -- a tie, which the
    right leg wins: it has left stance fewer times (a fixed priority would let the same
    side lead every wave).  The legs never swing together."""
    seg = 5
    assert has_priority(seg, Side.LEFT)
    counts = {Side.LEFT: lambda k: 1 if k < 20 else 2, Side.RIGHT: lambda k: 0 if k < 20 else 1}
    legs, hist = _run_pair(CFG, seg, 40, lambda k, s: counts[s](k))

    def first_departure(side, after):
        return next(k for k in range(after, len(hist)) if hist[k][side] is not Mode.STANCE)

    assert first_departure(Side.LEFT, 0) < 20 and first_departure(Side.RIGHT, 0) >= 20
    assert first_departure(Side.RIGHT, 20) < first_departure(Side.LEFT, 20)
    assert (legs[Side.LEFT].leave_count, legs[Side.RIGHT].leave_count) == (2, 1)
    assert legs[Side.RIGHT].partner_leave_count == legs[Side.LEFT].leave_count
    assert not any(h[Side.LEFT] is not Mode.STANCE and h[Side.RIGHT] is not Mode.STANCE for h in hist)


# ----------------------------------------------------------------------------- 1 -> 2 -> 3 -> 4

@pytest.mark.parametrize("side", list(Side))
def test_middle_leg_swing_and_landing(side):
    seg = 4
    a = MiddleLegAutomaton(CFG, seg, side)
    a.mode = Mode.LEAVING
    p_up = modes.midair_point(GAIT, side)
    # 1: still far from P_up
    r = a.step(leg_state(seg, side, stance_tip(side), contact=False), middle_inputs(seg, side))
    assert r.mode is Mode.LEAVING and r.fired is None and np.allclose(r.desired_tip, p_up)
    # 1 -> 2 at P_up (within midair_tolerance)
    near = p_up + np.array([0.0, 0.0, 0.9 * GAIT.midair_tolerance_m])
    r = a.step(leg_state(seg, side, near, contact=False), middle_inputs(seg, side, fore_x=OUT_OF_REACH))
    assert r.mode is Mode.MIDAIR and (int(r.fired.source), int(r.fired.target)) == (1, 2)
    assert Event.GET in r.out_events and np.allclose(a.fore_seen, back(side, OUT_OF_REACH))
    # 2: fore tip not yet in Area 1 / fore leg swinging: stay at P_up, Get every tick
    for fore_x, fore_mode in ((OUT_OF_REACH, Mode.STANCE), (IN_REACH, Mode.APPROACHING)):
        r = a.step(leg_state(seg, side, p_up, contact=False),
                   middle_inputs(seg, side, fore_x=fore_x, fore_mode=fore_mode))
        assert r.mode is Mode.MIDAIR and r.fired is None and Event.GET in r.out_events
        assert np.allclose(r.desired_tip, p_up)
    # 2 -> 3: the fore tip (in stance) has entered Area 1; Update(P_new_i) of eq. (2)
    yaw = 0.05
    r = a.step(leg_state(seg, side, p_up, contact=False, yaw=yaw), middle_inputs(seg, side, fore_x=IN_REACH))
    assert r.mode is Mode.APPROACHING and (int(r.fired.source), int(r.fired.target)) == (2, 3)
    assert Event.UPDATE in r.out_events
    expected = modes.new_contact_point(back(side, IN_REACH), yaw, 0.0, side, W, L,
                                       GAIT.relay_offset_radius_m)
    assert np.allclose(a.p_new, expected)
    # 3: approaching, P_new_i updated from the fore leg's latest contact point every tick
    r = a.step(leg_state(seg, side, p_up, contact=False, yaw=yaw),
               middle_inputs(seg, side, fore_x=IN_REACH + 0.01))
    assert r.mode is Mode.APPROACHING and Event.UPDATE in r.out_events
    expected = modes.new_contact_point(back(side, IN_REACH + 0.01), yaw, 0.0, side, W, L,
                                       GAIT.relay_offset_radius_m)
    above = expected - np.array([0.0, 0.0, GAIT.landing.approach_height_m])   # from above, still far
    assert np.allclose(a.p_new, expected) and np.allclose(r.desired_tip, above)
    assert r.contact.contact_count == 0
    # 3 -> 4 on touchdown: Delta inherited from the fore leg, Contact counter + 1
    r = a.step(leg_state(seg, side, expected, contact=True, yaw=yaw),
               middle_inputs(seg, side, fore_x=IN_REACH + 0.01, delta=0.0137))
    assert r.mode is Mode.STANCE and (int(r.fired.source), int(r.fired.target)) == (3, 4)
    assert r.fired.in_event is Event.TOUCHDOWN
    assert r.out_events[:2] == (Event.INHERIT_DELTA, Event.CONTACT) and Event.IN_MODE_4 in r.out_events
    assert a.propulsion_distance == 0.0137 and r.fore_position.propulsion_distance == 0.0137
    assert r.contact.contact_count == 1 and a.contact_count == 1
    assert r.in_mode_4.in_mode_4
    assert np.allclose(r.fore_position.contact_point, expected)       # the new contact point


@pytest.mark.parametrize("side", list(Side))
def test_middle_leg_approaches_its_point_from_above(side):
    """gait.landing.approach_height_m: in mode 3 the set point is that far above P_new_i
    until the tip is over it (within midair_tolerance_m), then P_new_i; 0 (the paper) aims
    straight at P_new_i."""
    seg, height = 5, 0.02
    for h in (height, 0.0):
        a = MiddleLegAutomaton(replace_flat(CFG, {"gait.landing.approach_height_m": h}), seg, side)
        a.mode = Mode.MIDAIR
        p_up = modes.midair_point(GAIT, side)
        r = a.step(leg_state(seg, side, p_up, contact=False), middle_inputs(seg, side))
        assert r.mode is Mode.APPROACHING
        p_new = a.p_new.copy()
        r = a.step(leg_state(seg, side, p_up, contact=False), middle_inputs(seg, side))
        assert np.allclose(r.desired_tip, p_new - np.array([0.0, 0.0, h]))       # far: from above
        over = p_new - np.array([0.0, 0.0, 0.05])                                  # over the point
        r = a.step(leg_state(seg, side, over, contact=False), middle_inputs(seg, side))
        assert np.allclose(r.desired_tip, p_new)


def test_touchdown_outside_mode_3_is_no_event_and_no_touchdown_keeps_mode_3():
    side, seg = Side.LEFT, 2
    a = MiddleLegAutomaton(CFG, seg, side)
    a.mode = Mode.MIDAIR
    r = a.step(leg_state(seg, side, modes.midair_point(GAIT, side), contact=True),
               middle_inputs(seg, side, fore_x=OUT_OF_REACH))
    assert r.mode is Mode.MIDAIR
    a.mode = Mode.APPROACHING
    for k in range(40):                 # never touching: stays in 3 (the landing search goes down)
        r = a.step(leg_state(seg, side, a.p_new, contact=False, tick=k), middle_inputs(seg, side))
        assert r.mode is Mode.APPROACHING
    assert r.desired_tip[2] > a.p_new[2]               # searching below P_new_i
    assert r.desired_tip[2] <= a.p_new[2] + GAIT.landing.max_search_m + 1e-12


def test_new_contact_point_is_kept_inside_the_control_area():
    side, seg = Side.RIGHT, 3
    a = MiddleLegAutomaton(CFG, seg, side)
    a.mode = Mode.MIDAIR
    far_out = ForeLegPosition(0, seg - 1, side, 4, back(side, IN_REACH, y=0.9),
                              back(side, IN_REACH, y=0.9), 0.01)
    a.step(leg_state(seg, side, modes.midair_point(GAIT, side), contact=False),
           NeighbourInputs(fore=far_out, rear=rear_msg(seg, side, 0), partner=partner_msg(seg, side)))
    assert a.mode is Mode.APPROACHING
    from fcp_gait_ros.core.control_area import control_area
    box = control_area(CFG)
    assert box.contains(a.p_new) and math.isclose(a.p_new[1], box.upper[1])


# ----------------------------------------------------------------------------- stance readings

@pytest.mark.parametrize("side", list(Side))
def test_stance_set_point(side):
    """Eq. (5) with both legs down; hold while the partner swings; brace behind P_target."""
    seg = 4
    a = MiddleLegAutomaton(CFG, seg, side)
    target = modes.target_point(GAIT, side)
    tip = stance_tip(side)
    r = a.step(leg_state(seg, side, tip), middle_inputs(seg, side))
    assert np.allclose(r.desired_tip, modes.stance_desired_point(tip, target, a.propulsion_distance))
    assert math.isclose(float(np.linalg.norm(r.desired_tip - tip)), a.propulsion_distance)
    r = a.step(leg_state(seg, side, tip), middle_inputs(seg, side, partner_in=False))
    assert np.allclose(r.desired_tip, tip)
    behind = back(side, GAIT.control_area.lx_m / 2.0 + 0.05)
    r = a.step(leg_state(seg, side, behind), middle_inputs(seg, side))
    assert np.allclose(r.desired_tip, target)


#: What switches each mechanism on, from the paper (the keys SWITCHES must name).
SWITCH_ON = {
    Mechanism.SINGLE_STANCE_HOLD: {"gait.stance.propel_in_single_stance": False},
    Mechanism.BRACE_AT_TARGET: {"gait.stance.brace_at_target": True},
    Mechanism.HOLD_SUPPORT: {"gait.stance.hold_support": True},
    Mechanism.LOAD_SHARING: {"gait.stance.hold_support": True, "gait.stance.load_gain_m": 0.0005},
    Mechanism.APPROACH_FROM_ABOVE: {"gait.landing.approach_height_m": 0.02},
    Mechanism.LIFT_WHEN_FORE_READY: {"gait.lift_when_fore_ready": True},
    Mechanism.FORE_READY_TIMEOUT: {"gait.lift_when_fore_ready": True, "gait.fore_ready_timeout_s": 2.0},
    Mechanism.FORE_READY_LATCH: {"gait.lift_when_fore_ready": True, "gait.fore_ready_timeout_s": 2.0,
                                 "gait.fore_ready_latch": True},
    Mechanism.REACH_TIMEOUT: {"gait.allocation.reach_timeout_s": 2.0},
    Mechanism.MIDAIR_TIMEOUT: {"gait.midair_timeout_s": 2.0},
    Mechanism.HEADING_HOLD: {"gait.propulsion.heading_gain_m_per_rad": 0.015},
    Mechanism.POINT_HEADING_HOLD: {"gait.allocation.hold_heading": True},
    Mechanism.HEADING_TRACKING: {"gait.steering.heading_tracking": True},
    Mechanism.DELTA_RELAY_EVERY_TICK: {"gait.steering.delta_relay": "every_tick"},
    Mechanism.SYMMETRIC_RELAY: {"gait.steering.delta_relay": "symmetric"},
    Mechanism.REST_WHEN_STOPPED: {"gait.steering.rest_when_stopped": True},
    Mechanism.REST_DAMPING: {"gait.steering.rest_when_stopped": True, "gait.kd_at_rest": 7.0},
    Mechanism.REST_LANDING_BELOW: {"gait.steering.rest_when_stopped": True, "gait.steering.rest_landing": "below"},
    Mechanism.REST_YAW_HOLD: {"gait.steering.rest_when_stopped": True, "gait.steering.rest_yaw_hold_radius_m": 0.05},
}
#: the mechanisms another one needs (load sharing moves the held depth of hold support;
#: the fore-ready timeout ends the wait of lift-when-fore-ready, and the latch keeps it ended)
NEEDS = {Mechanism.LOAD_SHARING: {Mechanism.HOLD_SUPPORT},
         Mechanism.FORE_READY_TIMEOUT: {Mechanism.LIFT_WHEN_FORE_READY},
         Mechanism.FORE_READY_LATCH: {Mechanism.LIFT_WHEN_FORE_READY, Mechanism.FORE_READY_TIMEOUT},
         Mechanism.SYMMETRIC_RELAY: {Mechanism.DELTA_RELAY_EVERY_TICK},
         Mechanism.REST_DAMPING: {Mechanism.REST_WHEN_STOPPED},
         Mechanism.REST_LANDING_BELOW: {Mechanism.REST_WHEN_STOPPED},
         Mechanism.REST_YAW_HOLD: {Mechanism.REST_WHEN_STOPPED}}


def test_the_paper_overlay_switches_every_mechanism_off_and_each_key_switches_one_on():
    """config/paper.yaml leaves only the landing search (no switch: without it a tip that
    reached P_new_i above the ground would hover for ever); each mechanism's key, set
    alone on the paper, switches on that mechanism (and what it needs) and nothing else."""
    assert mechanisms_of(PAPER.gait) == {Mechanism.LANDING_SEARCH}
    assert set(SWITCH_ON) == set(Mechanism) - {Mechanism.LANDING_SEARCH}
    keys = set(flatten(PAPER))
    for mechanism, overrides in SWITCH_ON.items():
        key = SWITCHES[mechanism].key
        assert key in keys and key in overrides, mechanism
        on = mechanisms_of(replace_flat(PAPER, overrides).gait)
        expected = {Mechanism.LANDING_SEARCH, mechanism} | NEEDS.get(mechanism, set())
        assert on == expected, mechanism
    assert SWITCHES[Mechanism.LANDING_SEARCH].key is None


@pytest.mark.parametrize("side", list(Side))
def test_the_paper_stance_law_is_eq_5_alone(side):
    """With the paper's configuration mode 4 aims at eq. (5) exactly -- also behind
    P_target, with the partner swinging, and on a pitched trunk (no brace, no hold, no
    support) -- and the stance law has no mechanism."""
    assert stance_law(PAPER.gait, side).names == ("eq5",)
    seg = 4
    a = MiddleLegAutomaton(PAPER, seg, side)
    target = modes.target_point(PAPER.gait, side)
    pitch = 0.3
    tilted = np.array([0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)])
    tips = [stance_tip(side), back(side, PAPER.gait.control_area.lx_m / 2.0 + 0.05), back(side, -0.1, z=0.1)]
    for k, (tip, partner_in, orientation) in enumerate(
            (t, p, o) for t in tips for p in (True, False) for o in (IDENTITY, tilted)):
        state = leg_state(seg, side, tip, tick=k)
        state.trunk_orientation = orientation
        r = a.step(state, middle_inputs(seg, side, partner_in=partner_in))
        assert r.mode is Mode.STANCE
        eq5 = modes.stance_desired_point(tip, target, a.propulsion_distance)
        assert r.desired_tip.tobytes() == eq5.tobytes()


def test_the_stance_law_composes_the_mechanisms_switched_on_in_a_fixed_order():
    def parts(overrides):
        law = stance_law(replace_flat(PAPER, overrides).gait, Side.LEFT)
        return [type(m) for m in law.mechanisms], law.names
    assert parts(SWITCH_ON[Mechanism.SINGLE_STANCE_HOLD]) == ([SingleStanceHold], ("eq5", "single_stance_hold"))
    assert parts(SWITCH_ON[Mechanism.BRACE_AT_TARGET])[0] == [BraceAtTarget]
    assert parts(SWITCH_ON[Mechanism.HOLD_SUPPORT])[0] == [HoldSupport]
    assert parts(SWITCH_ON[Mechanism.LOAD_SHARING])[0] == [LoadSharing]
    # load sharing without hold support is nothing: it moves the held depth
    assert parts({"gait.stance.load_gain_m": 0.0005})[0] == []
    every = {k: v for o in SWITCH_ON.values() for k, v in o.items()}
    assert parts(every)[1] == ("eq5", "single_stance_hold", "brace_at_target", "load_sharing")
    assert stance_law(CFG.gait, Side.RIGHT).names == ("eq5", "single_stance_hold", "brace_at_target",
                                                     "hold_support")


@pytest.mark.parametrize("side", list(Side))
def test_brace_wins_over_the_single_stance_hold(side):
    """A tip behind P_target is braced toward it even while the partner swings: the
    brace comes after the hold in the composition."""
    seg = 4
    a = MiddleLegAutomaton(CFG, seg, side)
    target = modes.target_point(GAIT, side)
    behind = back(side, GAIT.control_area.lx_m / 2.0 + 0.05)
    r = a.step(leg_state(seg, side, behind), middle_inputs(seg, side, partner_in=False))
    assert np.allclose(r.desired_tip, modes.stance_desired_point(behind, target, GAIT.stance.brace_max_lead_m))
    assert not np.allclose(r.desired_tip, behind)


def _load_leg_state(seg, side, tip, force):
    s = leg_state(seg, side, tip)
    s.normal_force = force
    return s


@pytest.mark.parametrize("side", list(Side))
def test_load_sharing_extends_an_unloaded_leg_and_retracts_an_overloaded_one(side):
    """Load sharing (docs/paper-notes.md): the held depth follows the leg's own normal
    force toward load_target_n, within its bounds; with load_gain_m 0 it is not there."""
    cfg = replace_flat(CFG, {"gait.stance.load_gain_m": 0.0005})
    stance = cfg.gait.stance
    seg, tip = 4, stance_tip(side)
    depths = {}
    for force in (0.0, stance.load_target_n, 10.0 * stance.load_target_n):
        a = MiddleLegAutomaton(cfg, seg, side)
        for _k in range(2000):           # 20 time constants of load_height_rate
            r = a.step(_load_leg_state(seg, side, tip, force), middle_inputs(seg, side))
        depths[force] = float(r.desired_tip[2])
    unloaded, shared, overloaded = (depths[f] for f in sorted(depths))
    assert math.isclose(shared, DEPTH, abs_tol=1e-9)            # carrying its share: L_z/2
    # the equilibrium of load_gain_m x error against load_height_rate x offset, in bounds
    reach = stance.load_gain_m / stance.load_height_rate
    assert math.isclose(unloaded - DEPTH, min(reach, stance.load_extend_m), rel_tol=1e-6)
    assert math.isclose(DEPTH - overloaded, min(reach, stance.load_retract_m), rel_tol=1e-6)
    # off: the unloaded leg holds L_z/2 exactly as before
    a = MiddleLegAutomaton(CFG, seg, side)
    for _k in range(50):
        r = a.step(_load_leg_state(seg, side, tip, 0.0), middle_inputs(seg, side))
    assert math.isclose(float(r.desired_tip[2]), DEPTH, abs_tol=1e-12)


@pytest.mark.parametrize("side", list(Side))
def test_a_leg_in_single_stance_aims_at_the_segment_share(side):
    """gait.stance.load_single_stance_factor: while the coupled leg is not in mode 4, the
    leg alone carries its segment, so it aims at factor x load_target_n. A leg reading
    twice the share retracts in double stance and extends in single stance (factor 3)."""
    cfg = replace_flat(CFG, {"gait.stance.load_gain_m": 0.0005,
                             "gait.stance.load_single_stance_factor": 3.0})
    seg, tip = 4, stance_tip(side)
    force = 2.0 * cfg.gait.stance.load_target_n
    depth = {}
    for partner_in in (True, False):
        a = MiddleLegAutomaton(cfg, seg, side)
        for _k in range(200):
            r = a.step(_load_leg_state(seg, side, tip, force),
                       middle_inputs(seg, side, partner_in=partner_in))
        depth[partner_in] = float(r.desired_tip[2])
    assert depth[True] < DEPTH < depth[False]
    # factor 1: the partner's mode does not change the share
    cfg1 = replace_flat(CFG, {"gait.stance.load_gain_m": 0.0005, "gait.stance.load_single_stance_factor": 1.0})
    a, b = MiddleLegAutomaton(cfg1, seg, side), MiddleLegAutomaton(cfg1, seg, side)
    for _k in range(50):
        ra = a.step(_load_leg_state(seg, side, tip, force), middle_inputs(seg, side, partner_in=True))
        rb = b.step(_load_leg_state(seg, side, tip, force), middle_inputs(seg, side, partner_in=False))
    assert math.isclose(float(ra.desired_tip[2]), float(rb.desired_tip[2]))


def test_load_shared_depth_is_bounded_per_tick_and_in_total():
    stance = replace_flat(CFG, {"gait.stance.load_gain_m": 1.0}).gait.stance   # a huge gain
    goal = DEPTH
    d = modes.load_shared_depth(goal, 0.0, goal, stance)
    assert math.isclose(d - goal, stance.support_rate_m)                 # one step at most
    for _ in range(1000):
        d = modes.load_shared_depth(d, 0.0, goal, stance)
    assert math.isclose(d, goal + stance.load_extend_m)
    for _ in range(1000):
        d = modes.load_shared_depth(d, 1e6, goal, stance)
    assert math.isclose(d, goal - stance.load_retract_m)
    est = 0.0
    for _ in range(10):
        est = modes.filtered_load(est, 100.0, stance.load_filter)
    assert math.isclose(est, 100.0 * (1.0 - (1.0 - stance.load_filter) ** 10))


# ----------------------------------------------------------------------------- end leg

@pytest.mark.parametrize("side", list(Side))
def test_end_leg_leaves_at_the_end_line(side):
    a = EndLegAutomaton(CFG, N, side)
    inputs = NeighbourInputs(fore=fore_msg(N, side, IN_REACH), rear=None, partner=partner_msg(N, side))
    before = back(side, GAIT.end_line_x_m - 0.01)
    for k in range(10):
        r = a.step(leg_state(N, side, before, tick=k), inputs)
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave
    after = back(side, GAIT.end_line_x_m + 0.001)
    r = a.step(leg_state(N, side, after, tick=10), inputs)
    assert r.mode is Mode.STANCE and r.in_mode_4.ready_to_leave           # announce
    r = a.step(leg_state(N, side, after, tick=11), inputs)
    assert r.mode is Mode.LEAVING and r.fired.in_event is None and "End line" in r.fired.label
    # the End line also waits for the partner
    b = EndLegAutomaton(CFG, N, side)
    swinging = NeighbourInputs(fore=inputs.fore, rear=None, partner=partner_msg(N, side, in_mode_4=False))
    for k in range(5):
        assert b.step(leg_state(N, side, after, tick=k), swinging).mode is Mode.STANCE
    assert b.step(leg_state(N, side, after, tick=5), inputs).mode is Mode.LEAVING


@pytest.mark.parametrize("side", list(Side))
def test_end_leg_past_the_end_line_leaves_once_its_wait_for_the_fore_point_is_over_with_the_latch(side):
    """gait.fore_ready_latch for an end leg: past the End line with its fore point out of
    reach (a stalled body), it announces after gait.fore_ready_timeout_s and leaves a tick
    later -- the wait stays over, though the 4 -> 1 guard asks for the exit condition
    again.  Without the latch (shipped) the wait restarts in the tick it ended and the leg
    never leaves: the stairs deadlock of docs/paper-notes.md, "Fore-ready latch".  A
    middle leg's wait stays over too while its partner swings: it leaves when the partner
    lands."""
    timeout = 0.5
    wait_ticks = round(timeout / CFG.sim.control_dt_s)
    inputs = NeighbourInputs(fore=fore_msg(N, side, OUT_OF_REACH), rear=None, partner=partner_msg(N, side))
    after = back(side, GAIT.end_line_x_m + 0.001)
    modes = {}
    for latch in (False, True):
        cfg = replace_flat(CFG, {"gait.fore_ready_timeout_s": timeout, "gait.fore_ready_latch": latch})
        a = EndLegAutomaton(cfg, N, side)
        modes[latch] = [a.step(leg_state(N, side, after, tick=k), inputs).mode for k in range(3 * wait_ticks)]
    assert modes[True].index(Mode.LEAVING) == wait_ticks + 1
    assert set(modes[False]) == {Mode.STANCE}
    b = MiddleLegAutomaton(replace_flat(CFG, {"gait.fore_ready_timeout_s": timeout, "gait.fore_ready_latch": True}),
                           3, side)
    tip = stance_tip(side)
    for k in range(wait_ticks + 20):                     # the partner swings all along the wait
        r = b.step(leg_state(3, side, tip, tick=k), middle_inputs(3, side, rear=1, partner_in=False,
                                                                   fore_x=OUT_OF_REACH))
        assert r.mode is Mode.STANCE
    assert r.in_mode_4.ready_to_leave                    # still ready 20 ticks after the wait
    r = b.step(leg_state(3, side, tip, tick=k + 1), middle_inputs(3, side, rear=1, fore_x=OUT_OF_REACH))
    assert r.mode is Mode.LEAVING


def test_end_leg_lands_like_a_middle_leg():
    side = Side.LEFT
    a = EndLegAutomaton(CFG, N, side)
    a.mode = Mode.MIDAIR
    inputs = NeighbourInputs(fore=fore_msg(N, side, IN_REACH, delta=0.009), rear=None,
                             partner=partner_msg(N, side))
    r = a.step(leg_state(N, side, modes.midair_point(GAIT, side), contact=False), inputs)
    assert r.mode is Mode.APPROACHING
    r = a.step(leg_state(N, side, a.p_new, contact=True), inputs)
    assert r.mode is Mode.STANCE and a.propulsion_distance == 0.009 and r.contact.contact_count == 1


# ----------------------------------------------------------------------------- first leg

def steering(command: Command, sequence: int = 0):
    return allocation.steering_for(GAIT, command, 0, sequence)


@pytest.mark.parametrize("side", list(Side))
def test_first_leg_allocates_at_4_to_1_and_approaches_when_p_new_enters_a1(side):
    a = FirstLegAutomaton(CFG, 1, side)
    tip = stance_tip(side)

    def inputs(rear, command=Command.FORWARD):
        return NeighbourInputs(fore=None, rear=rear_msg(1, side, rear), partner=partner_msg(1, side),
                               steering=steering(command))

    assert a.step(leg_state(1, side, tip, tick=0), inputs(0)).mode is Mode.STANCE
    assert a.p_new_odom is None
    a.step(leg_state(1, side, tip, tick=1), inputs(1))                          # announce
    r = a.step(leg_state(1, side, tip, tick=2), inputs(1))
    assert r.mode is Mode.LEAVING and r.fired.out_events == (Event.CONSUME_CONTACT, Event.ALLOCATE)
    expected = allocation.new_first_contact_point(CFG, side, AllocationMode.FORWARD, np.full(3, DEPTH), 0.0)
    assert np.allclose(a.p_new, expected)
    # P_new_1 is kept in odom: the trunk at x = 0 there
    assert np.allclose(a.p_new_odom[0], GAIT.allocation.front_x_m)
    # 1 -> 2 at P_up
    r = a.step(leg_state(1, side, modes.midair_point(GAIT, side), contact=False), inputs(1))
    assert r.mode is Mode.MIDAIR
    # 2: P_new_1 still ahead of A_1's front face (tip sphere): stay
    front = GAIT.control_area.lx_m / 2.0 + CFG.robot.tip.radius_m          # -x_back of the face
    short = GAIT.allocation.front_x_m - front - 0.005
    r = a.step(leg_state(1, side, modes.midair_point(GAIT, side), contact=False, trunk_x=short), inputs(1))
    assert r.mode is Mode.MIDAIR and r.fired is None
    # the trunk walked on: P_new_1 has entered A_1 -> 3
    on = GAIT.allocation.front_x_m - front + 0.005
    r = a.step(leg_state(1, side, modes.midair_point(GAIT, side), contact=False, trunk_x=on), inputs(1))
    assert r.mode is Mode.APPROACHING and (int(r.fired.source), int(r.fired.target)) == (2, 3)
    p_leg = back(side, -(GAIT.allocation.front_x_m - on))
    assert np.allclose(a.p_new, p_leg)
    # approaching from H above (Fig. 10) until over the point
    assert np.allclose(r.desired_tip, p_leg - np.array([0.0, 0.0, GAIT.allocation.obstacle_clearance_m]))
    # touchdown: Delta_1 from the operator's steering for this side
    r = a.step(leg_state(1, side, p_leg, contact=True, trunk_x=on), inputs(1, Command.LEFT))
    assert r.mode is Mode.STANCE and r.contact.contact_count == 1
    assert a.propulsion_distance == steering(Command.LEFT).propulsion_distance(side)


@pytest.mark.parametrize("side", list(Side))
def test_reach_timeout_pulls_p_new_1_into_a1_for_a_head_that_cannot_advance(side):
    """gait.allocation.reach_timeout_s: a first leg that has waited that long in mode 2
    for P_new_1 (the head stalled) takes the nearest point of A_1's footprint (plus the tip
    radius), at the point's depth; 0 (CFG) waits for ever."""
    timeout = 0.3
    wait_ticks = round(timeout / CFG.sim.control_dt_s)
    front = GAIT.control_area.lx_m / 2.0 + CFG.robot.tip.radius_m          # -x_back of the face
    for cfg, expect_reach in ((replace_flat(CFG, {"gait.allocation.reach_timeout_s": timeout}), True),
                              (CFG, False)):
        a = FirstLegAutomaton(cfg, 1, side)
        inputs = NeighbourInputs(fore=None, rear=rear_msg(1, side, 1), partner=partner_msg(1, side),
                                 steering=steering(Command.FORWARD))
        tip = stance_tip(side)
        a.step(leg_state(1, side, tip, tick=0), inputs)
        a.step(leg_state(1, side, tip, tick=1), inputs)                  # announce, then leave
        assert a.step(leg_state(1, side, tip, tick=2), inputs).mode is Mode.LEAVING
        p_up = modes.midair_point(GAIT, side)
        assert a.step(leg_state(1, side, p_up, contact=False), inputs).mode is Mode.MIDAIR
        seen = []
        for k in range(2 * wait_ticks):                                  # the trunk stays at x = 0
            seen.append(a.step(leg_state(1, side, p_up, contact=False, tick=3 + k), inputs).mode)
        if not expect_reach:
            assert all(m is Mode.MIDAIR for m in seen)
            continue
        assert seen.index(Mode.APPROACHING) == wait_ticks               # waited timeout_s in mode 2
        assert np.allclose(a.p_new, back(side, -front))                   # on A_1's front face
        assert math.isclose(float(a.p_new[2]), DEPTH)                     # at the ground's depth


@pytest.mark.parametrize("side", list(Side))
def test_first_leg_point_stays_on_ground_below_its_area(side):
    """A step down (the far side of the box): the probe sees ground 0.15 m below A_1's
    bottom face.  P_new_1 stays on that ground -- lifted into A_1 it would leave the tip
    hovering 0.15 m above it at the end of its landing search -- and still enters A_1
    by its footprint."""
    a = FirstLegAutomaton(CFG, 1, side)
    low = GAIT.control_area.lz_m / 2.0 + 0.15
    assert low > a.area.upper[2]
    tip = stance_tip(side)
    inputs = NeighbourInputs(fore=None, rear=rear_msg(1, side, 1), partner=partner_msg(1, side),
                             steering=steering(Command.FORWARD))
    a.step(leg_state(1, side, tip, tick=0, probe=np.full(3, low)), inputs)
    a.step(leg_state(1, side, tip, tick=1, probe=np.full(3, low)), inputs)
    assert a.mode is Mode.LEAVING
    assert math.isclose(a.p_new[2], low)
    a.mode = Mode.MIDAIR
    on = GAIT.allocation.front_x_m                     # the trunk walked X_fr on: point at x = 0
    r = a.step(leg_state(1, side, modes.midair_point(GAIT, side), contact=False, trunk_x=on), inputs)
    assert r.mode is Mode.APPROACHING and math.isclose(a.p_new[2], low)


def test_first_leg_turn_allocation_and_heading_reference():
    side = Side.RIGHT
    a = FirstLegAutomaton(CFG, 1, side)
    tip = stance_tip(side)
    inputs = NeighbourInputs(fore=None, rear=rear_msg(1, side, 1), partner=partner_msg(1, side),
                             steering=steering(Command.LEFT, sequence=1))
    a.step(leg_state(1, side, tip, tick=0), inputs)
    a.step(leg_state(1, side, tip, tick=1), inputs)
    assert a.mode is Mode.LEAVING
    # the reference heading latched at the new command and turned left for two ticks
    rate = GAIT.allocation.turn_rate_rad_per_s * CFG.sim.control_dt_s
    assert math.isclose(a.heading_reference, 2 * rate)
    error = min(2 * rate, allocation.turn_angle(CFG))
    expected = allocation.new_first_contact_point(CFG, side, AllocationMode.LEFT, np.full(3, DEPTH),
                                                  error if GAIT.allocation.hold_heading else None)
    assert np.allclose(a.p_new, expected)
    assert math.isclose(a.p_new[1], GAIT.allocation.outer_y_m)           # right leg is outer


def _touchdown_delta(cfg, side, command, yaw_after):
    """Delta_1 a first leg takes at touchdown, its head yawed by ``yaw_after`` [rad] since
    the operator's command was latched (at yaw 0)."""
    a = FirstLegAutomaton(cfg, 1, side)
    inputs = NeighbourInputs(fore=None, rear=rear_msg(1, side, 0), partner=partner_msg(1, side),
                             steering=allocation.steering_for(cfg.gait, command, 0, 1))
    a.step(leg_state(1, side, stance_tip(side)), inputs)             # latches the reference
    a.mode = Mode.APPROACHING
    state = leg_state(1, side, stance_tip(side), contact=True, tick=1)
    state.trunk_orientation = np.array([0.0, 0.0, math.sin(yaw_after / 2), math.cos(yaw_after / 2)])
    r = a.step(state, inputs)
    assert r.mode is Mode.STANCE
    return a.propulsion_distance


@pytest.mark.parametrize("gain", [0.0, 0.015, 1.0])
def test_heading_hold_shifts_forward_delta_toward_the_latched_heading(gain):
    """Walking forward, a head yawed right of the heading it had at the command (error
    > 0) gets the stroke speeds of a left turn: right Delta_1 up, left down, by gain x
    error, within [turn_slow_m, turn_fast_m]; gain 0 is the paper's open loop."""
    cfg = replace_flat(CFG, {"gait.propulsion.heading_gain_m_per_rad": gain})
    prop = cfg.gait.propulsion
    error = 0.1                                                       # rad, head yawed right
    left = _touchdown_delta(cfg, Side.LEFT, Command.FORWARD, -error)
    right = _touchdown_delta(cfg, Side.RIGHT, Command.FORWARD, -error)
    def expect(sign):
        return min(prop.turn_fast_m, max(prop.turn_slow_m, prop.straight_m + sign * gain * error))
    assert math.isclose(left, expect(-1.0)) and math.isclose(right, expect(+1.0))
    if gain > 0.0:
        assert left < prop.straight_m < right
    # mirrored error, mirrored speeds
    assert math.isclose(_touchdown_delta(cfg, Side.LEFT, Command.FORWARD, +error), right)


def test_heading_hold_leaves_turns_and_stop_to_the_operator():
    cfg = replace_flat(CFG, {"gait.propulsion.heading_gain_m_per_rad": 0.05})
    for command in (Command.LEFT, Command.RIGHT, Command.STOP):
        for side in Side:
            expected = allocation.steering_for(cfg.gait, command, 0, 1).propulsion_distance(side)
            assert math.isclose(_touchdown_delta(cfg, side, command, -0.1), expected)


def test_first_leg_has_no_fore_and_needs_no_fore_message():
    side = Side.LEFT
    a = FirstLegAutomaton(CFG, 1, side)
    a.mode = Mode.MIDAIR
    r = a.step(leg_state(1, side, modes.midair_point(GAIT, side), contact=False),
               NeighbourInputs(fore=None, rear=rear_msg(1, side, 0), partner=partner_msg(1, side),
                               steering=steering(Command.FORWARD)))
    assert r.mode is Mode.MIDAIR and Event.GET not in r.out_events      # no P_new_1 yet: waits


# ----------------------------------------------------------------------------- literal guard

def test_literal_in_mode_4_guard_lets_both_legs_of_a_segment_swing_together():
    """Literal reading: leave on Contact when the partner is *not* in mode 4.  Its partner
    already swinging, a leg leaves at once: both legs of the segment are in the air -- the
    opposite of "to avoid the both legs being the swing phase simultaneously"."""
    literal = replace_flat(CFG, {"gait.in_mode_4_guard": "literal"})
    seg = 5
    left, right = MiddleLegAutomaton(literal, seg, Side.LEFT), MiddleLegAutomaton(literal, seg, Side.RIGHT)
    right.mode = Mode.LEAVING                                          # partner in swing
    r_right = right.step(leg_state(seg, Side.RIGHT, stance_tip(Side.RIGHT), contact=False),
                         middle_inputs(seg, Side.RIGHT))
    r_left = left.step(leg_state(seg, Side.LEFT, stance_tip(Side.LEFT)),
                       NeighbourInputs(fore=fore_msg(seg, Side.LEFT, IN_REACH), rear=rear_msg(seg, Side.LEFT, 1),
                                       partner=r_right.in_mode_4))
    assert r_left.mode is Mode.LEAVING and r_right.mode is Mode.LEAVING     # both swing
    # ... and with the partner in stance it never leaves
    still = MiddleLegAutomaton(literal, seg, Side.LEFT)
    for k in range(10):
        r = still.step(leg_state(seg, Side.LEFT, stance_tip(Side.LEFT), tick=k),
                       middle_inputs(seg, Side.LEFT, rear=1, partner_in=True))
        assert r.mode is Mode.STANCE
    # the partner_in_stance reading refuses the first case
    reading = MiddleLegAutomaton(CFG, seg, Side.LEFT)
    for k in range(10):
        r = reading.step(leg_state(seg, Side.LEFT, stance_tip(Side.LEFT), tick=k),
                         NeighbourInputs(fore=fore_msg(seg, Side.LEFT, IN_REACH),
                                         rear=rear_msg(seg, Side.LEFT, 1), partner=r_right.in_mode_4))
        assert r.mode is Mode.STANCE


# ----------------------------------------------------------------------------- messages

def test_outputs_are_values_not_shared_state():
    side, seg = Side.LEFT, 3
    a, b = MiddleLegAutomaton(CFG, seg, side), MiddleLegAutomaton(CFG, seg + 1, side)
    assert a.p_new is not b.p_new and a.target is not b.target
    state = leg_state(seg, side, stance_tip(side))
    r = a.step(state, middle_inputs(seg, side))
    r.fore_position.tip_position[:] = 99.0
    r.fore_position.contact_point[:] = 99.0
    assert np.allclose(state.tip_position, stance_tip(side))
    assert r.fore_position.mode == 4 and r.fore_position.segment == seg and r.fore_position.side is side
    assert r.contact.segment == seg and r.in_mode_4.segment == seg
    assert isinstance(a, LegAutomaton)


@pytest.mark.parametrize("side", list(Side))
def test_p_new_1_enters_a1_by_its_footprint_whatever_its_depth(side):
    """P_new_1 stays on the ground in odom; a trunk that has since dropped (or pitched) sees
    it above A_1's depth range.  It still enters A_1 once its (x, y) does
    (docs/paper-notes.md, "P_new_1 in A_1")."""
    a = FirstLegAutomaton(CFG, 1, side)
    tip = stance_tip(side)

    def inputs(rear):
        return NeighbourInputs(fore=None, rear=rear_msg(1, side, rear), partner=partner_msg(1, side),
                               steering=steering(Command.FORWARD))

    def low(state, rise=0.25):
        state.trunk_position = state.trunk_position + np.array([0.0, 0.0, rise])
        return state

    a.step(leg_state(1, side, tip, tick=0), inputs(0))
    a.step(leg_state(1, side, tip, tick=1), inputs(1))
    a.step(leg_state(1, side, tip, tick=2), inputs(1))
    assert a.p_new is not None
    a.step(low(leg_state(1, side, modes.midair_point(GAIT, side), contact=False)), inputs(1))
    front = GAIT.control_area.lx_m / 2.0 + CFG.robot.tip.radius_m
    on = GAIT.allocation.front_x_m - front + 0.005
    r = a.step(low(leg_state(1, side, modes.midair_point(GAIT, side), contact=False, trunk_x=on)), inputs(1))
    assert a.p_new[2] > a.area.upper[2] + 0.04                        # below A_1's bottom face
    assert r.mode is Mode.APPROACHING


# ----------------------------------------------------------------------------- steering (ours)

def _yawed(state, yaw):
    state.trunk_orientation = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return state


def _tracked(**extra):
    return replace_flat(CFG, {"gait.steering.heading_tracking": True, **extra})


def _tracked_steering(cfg, command=Command.FORWARD, sequence=1, delta=0.008, rate=0.0):
    from fcp_gait_ros.core.messages import SteeringCommand
    alloc = AllocationMode.FORWARD
    return SteeringCommand(tick=0, command=command, allocation=alloc, propulsion_distance_left=delta,
                           propulsion_distance_right=delta, sequence=sequence, turn_rate=rate)


@pytest.mark.parametrize("side", list(Side))
def test_tracking_first_legs_steer_every_stance_tick_toward_psi_star(side):
    """psi* is latched at the head's own yaw; a head yawed right of it (error > 0) gets a
    larger Delta_1 on the right than on the left -- in the same stance phase, no
    touchdown needed -- and psi* goes out in the first legs' ForeLegPosition."""
    cfg = _tracked()
    a = FirstLegAutomaton(cfg, 1, side)
    inputs = NeighbourInputs(fore=None, rear=rear_msg(1, side, 0), partner=partner_msg(1, side),
                             steering=_tracked_steering(cfg))
    r0 = a.step(leg_state(1, side, stance_tip(side)), inputs)
    assert r0.fore_position.heading_reference == 0.0 and a.propulsion_distance == pytest.approx(0.008)
    r1 = a.step(_yawed(leg_state(1, side, stance_tip(side), tick=1), -0.1), inputs)
    assert r1.mode is Mode.STANCE and r1.fired is None                  # still the same stance phase
    assert (a.propulsion_distance > 0.008) == (side is Side.RIGHT)
    assert r1.fore_position.heading_reference == 0.0                    # psi* held under forward
    assert r1.fore_position.propulsion_distance == a.propulsion_distance   # every_tick relays it all


def test_paper_first_legs_publish_no_psi_star():
    a = FirstLegAutomaton(CFG, 1, Side.LEFT)
    r = a.step(leg_state(1, Side.LEFT, stance_tip(Side.LEFT)),
               NeighbourInputs(rear=rear_msg(1, Side.LEFT, 0), partner=partner_msg(1, Side.LEFT),
                               steering=steering(Command.FORWARD)))
    assert math.isnan(r.fore_position.heading_reference)


@pytest.mark.parametrize("relay, decay, expected", [("touchdown", 1.0, None), ("every_tick", 1.0, 0.012),
                                                    ("every_tick", 0.5, 0.010)])
def test_delta_relay(relay, decay, expected):
    """Paper: Delta_i changes only at touchdown.  every_tick: copied from the fore leg's
    message every tick, its asymmetry about the speed part times the decay."""
    cfg = replace_flat(CFG, {"gait.steering.delta_relay": relay, "gait.steering.asymmetry_decay": decay})
    seg, side = 3, Side.LEFT
    a = make_automaton(cfg, seg, side)
    before = a.propulsion_distance
    inputs = middle_inputs(seg, side, delta=0.012)
    inputs.fore.speed_propulsion_distance = 0.008
    r = a.step(leg_state(seg, side, stance_tip(side)), inputs)
    assert r.mode is Mode.STANCE and r.fired is None
    assert a.propulsion_distance == pytest.approx(before if expected is None else expected)


def test_symmetric_relay_passes_only_the_speed_part_tail_wards():
    cfg = _tracked(**{"gait.steering.delta_relay": "symmetric"})
    side = Side.RIGHT
    a = FirstLegAutomaton(cfg, 1, side)
    inputs = NeighbourInputs(rear=rear_msg(1, side, 0), partner=partner_msg(1, side), steering=_tracked_steering(cfg))
    a.step(leg_state(1, side, stance_tip(side)), inputs)
    r = a.step(_yawed(leg_state(1, side, stance_tip(side), tick=1), -0.1), inputs)
    assert a.propulsion_distance > 0.008
    assert r.fore_position.propulsion_distance == r.fore_position.speed_propulsion_distance == 0.008


def test_at_rest_a_leg_holds_its_tip_takes_no_step_and_a_leg_in_the_air_lands():
    """rest_when_stopped: Delta_i = 0 -> no new step (a pending rear Contact waits), the
    tip is held where it came to rest (eq. (5) with Delta = 0 would follow the measured
    tip); a leg at P_up lands as soon as its fore leg stands."""
    cfg = replace_flat(CFG, {"gait.steering.rest_when_stopped": True, "gait.steering.delta_relay": "every_tick"})
    seg, side = 4, Side.LEFT
    a = make_automaton(cfg, seg, side)
    tip = stance_tip(side)
    for k in range(3):                                 # rear landed: Contact pending
        r = a.step(leg_state(seg, side, tip, tick=k), middle_inputs(seg, side, rear=1, delta=0.0))
        assert r.mode is Mode.STANCE and not r.in_mode_4.ready_to_leave
        assert np.allclose(r.desired_tip, tip)
    moved = tip + np.array([0.02, 0.0, 0.0])           # the body slid: the set point stays
    r = a.step(leg_state(seg, side, moved, tick=3), middle_inputs(seg, side, rear=1, delta=0.0))
    assert np.allclose(r.desired_tip, tip)
    r = a.step(leg_state(seg, side, tip, tick=4), middle_inputs(seg, side, rear=1, delta=0.011))
    assert r.in_mode_4.ready_to_leave                  # walking again: the pending Contact counts
    b = make_automaton(cfg, seg, side)
    b.mode = Mode.MIDAIR
    r = b.step(leg_state(seg, side, modes.midair_point(GAIT, side), contact=False),
               middle_inputs(seg, side, fore_x=OUT_OF_REACH, delta=0.0))
    assert r.mode is Mode.APPROACHING


def _resting(landing: str):
    return replace_flat(CFG, {"gait.steering.rest_when_stopped": True, "gait.steering.delta_relay": "every_tick",
                              "gait.steering.rest_landing": landing})


@pytest.mark.parametrize("side", list(Side))
def test_at_rest_a_leg_in_the_air_lands_under_its_own_tip_with_rest_landing_below(side):
    """rest_landing: below -- at rest a leg in the air aims straight under where its tip is
    (that footprint clamped into A_i, at P_new_i's depth) and keeps that point while it
    lands; point (the default) aims at eq. (2)'s P_new_i clamped into A_i, a swing to A_i's
    front face here.  Walking again, the leg aims at eq. (2)'s point."""
    seg = 4
    tip = modes.midair_point(GAIT, side) + np.array([0.03, -0.02, 0.0])
    at_rest = middle_inputs(seg, side, fore_x=OUT_OF_REACH, delta=0.0)
    aimed = {}
    for landing in ("point", "below"):
        a = make_automaton(_resting(landing), seg, side)
        a.mode = Mode.MIDAIR
        r = a.step(leg_state(seg, side, tip, contact=False), at_rest)
        assert r.mode is Mode.APPROACHING and not r.at_rest        # in the air: not yet at rest
        aimed[landing] = a.p_new.copy()
        if landing == "below":
            swung = tip + np.array([0.05, 0.05, 0.02])               # the tip moves on: the point stays
            a.step(leg_state(seg, side, swung, contact=False, tick=1), at_rest)
            assert np.array_equal(a.p_new, aimed["below"])
            a.step(leg_state(seg, side, swung, contact=False, tick=2), middle_inputs(seg, side, fore_x=OUT_OF_REACH))
            assert np.allclose(a.p_new, aimed["point"])              # walking: eq. (2)'s point again
    front = -backward_sign(side) * GAIT.control_area.lx_m / 2.0       # A_i's front face (x)
    assert math.isclose(float(aimed["point"][0]), front)
    assert np.allclose(aimed["below"][:2], tip[:2]) and aimed["below"][2] == aimed["point"][2]
    area = control_area(CFG)
    a = make_automaton(_resting("below"), seg, side)
    a.mode = Mode.MIDAIR
    outside = np.array([0.0, area.upper[1] + 0.2, -0.1])              # beyond A_i's outer face
    a.step(leg_state(seg, side, outside, contact=False), at_rest)
    assert math.isclose(float(a.p_new[1]), area.upper[1])             # clamped into A_i


def test_a_leg_at_rest_asks_for_kd_at_rest_and_a_walking_one_for_kd():
    """gait.kd_at_rest: the LegCommand of a leg in stance with Delta_i = 0 carries it as the
    K_d of its motors; a walking leg's and a leg's in the air carry gait.kd; 0 means gait.kd."""
    seg, side = 4, Side.LEFT
    tip = stance_tip(side)
    for kd_at_rest, expected in ((7.0, 7.0), (0.0, CFG.gait.kd)):
        cfg = replace_flat(_resting("point"), {"gait.kd_at_rest": kd_at_rest})
        c = LegController(cfg, seg, side)
        command, _ = c.step(leg_state(seg, side, tip), middle_inputs(seg, side, delta=0.0))
        assert command.mode == Mode.STANCE and command.kd == expected
        command, _ = c.step(leg_state(seg, side, tip, tick=1), middle_inputs(seg, side, delta=0.011))
        assert command.kd == cfg.gait.kd
    c = LegController(replace_flat(_resting("point"), {"gait.kd_at_rest": 7.0}), seg, side)
    c.automaton.mode = Mode.MIDAIR
    command, _ = c.step(leg_state(seg, side, modes.midair_point(GAIT, side), contact=False),
                        middle_inputs(seg, side, fore_x=OUT_OF_REACH, delta=0.0))
    assert command.mode == Mode.APPROACHING and command.kd == CFG.gait.kd


def test_a_leg_at_rest_keeps_its_measured_yaw_for_a_tip_near_the_coxa_axis_and_a_walking_leg_does_not():
    """gait.steering.rest_yaw_hold_radius_m: at rest, a held tip within that radius of the
    coxa's axis gets the measured yaw (here 0) as its set point; walking, the yaw that
    points at the tip (near the axis, far from 0)."""
    seg, side = 4, Side.LEFT
    near_axis = np.array([0.004, 0.003, DEPTH])
    cfg = replace_flat(_resting("point"), {"gait.steering.rest_yaw_hold_radius_m": 0.05})
    yaws = {}
    for delta in (0.0, 0.011):
        c = LegController(cfg, seg, side)
        c.automaton.rest_point = near_axis.copy() if delta == 0.0 else None
        command, _ = c.step(leg_state(seg, side, near_axis), middle_inputs(seg, side, delta=delta))
        yaws[delta] = float(command.desired_joint_angles[0])
    assert yaws[0.0] == 0.0 and abs(yaws[0.011]) > 0.5
