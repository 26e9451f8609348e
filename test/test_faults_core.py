"""Faults in the pure core: the fault plan of a scenario, the tick join around absent
neighbours, and a restarted leg rebuilding its automaton from what it observes -- for
every role (first, middle, end) and every mode a leg can die in (docs/graph.md, "Failure
model").  No ROS, no PyBullet: the automata and the join are fed by hand.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.automaton import TIE_BREAK_TICKS, Mode, NeighbourInputs, make_automaton
from fcp_gait_ros.core.config import load_config, replace_flat
from fcp_gait_ros.core.control_area import control_area
from fcp_gait_ros.core.controller import LegController
from fcp_gait_ros.core.errors import ScenarioError
from fcp_gait_ros.core.faults import HELD_MODE, FaultLog, FaultPlan, fore_relay, held_command, rear_relay
from fcp_gait_ros.core.frames import Side, backward_sign
from fcp_gait_ros.core.messages import NAN3, Command, Contact, ForeLegPosition, InMode4, LegCommand, LegState
from fcp_gait_ros.core.operator_logic import Operator
from fcp_gait_ros.core.scenario import parse_scenario
from fcp_gait_ros.core.tickjoin import Source, TickJoin
from fcp_gait_ros.core.validate import (
    Rejections,
    check_fore_position,
    check_leg_command,
    check_leg_state,
    check_stamp,
    check_steering,
)

CFG = load_config()
N = CFG.robot.segments
DT = CFG.sim.control_dt_s
GAIT = CFG.gait
DEPTH = GAIT.control_area.lz_m / 2.0
L = CFG.robot.joint_offset_m
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
CFG_AREA = control_area(CFG)


def scenario(*faults, duration=30.0):
    return parse_scenario({"name": "t", "duration_s": duration, "terrain": {"type": "flat"},
                           "commands": [{"t": 0.0, "command": "forward"}], "faults": list(faults)}, "t.yaml")


def plan_of(*faults, disabled=()):
    return FaultPlan.from_scenario(CFG, scenario(*faults), disabled)


# ============================================================================ the plan

def test_fault_entries_become_outages_and_topic_faults_in_ticks():
    plan = plan_of({"t": 10.0, "fault": "kill", "node": "L5"},
                   {"t": 12.0, "fault": "kill", "node": "R8", "respawn": False},
                   {"t": 3.0, "fault": "stop", "node": "operator", "duration_s": 2.0},
                   {"t": 5.0, "fault": "delay", "topic": "/fcp/leg_L4/position", "duration_s": 0.5,
                    "delay_s": 0.05}, disabled=["R2"])
    by = {o.node: o for o in plan.outages}
    assert (by["leg_L5"].kind, by["leg_L5"].start, by["leg_L5"].end) == ("kill", 1000, 1050)  # rejoin 0.5 s
    assert (by["leg_R8"].kind, by["leg_R8"].end, by["leg_R8"].for_good) == ("lost", None, True)
    assert (by["operator"].kind, by["operator"].start, by["operator"].end) == ("stop", 300, 500)
    assert (by["leg_R2"].start, by["leg_R2"].origin) == (0, "--disable-leg")
    assert plan.absent(5, Side.LEFT, 999) is False and plan.absent(5, Side.LEFT, 1000)
    assert plan.absent(5, Side.LEFT, 1049) and not plan.absent(5, Side.LEFT, 1050)
    assert plan.absent(8, Side.RIGHT, 10**6)
    f = plan.topic_fault("/fcp/leg_L4/position", 520)
    assert (f.kind, f.start, f.end, f.delay) == ("delay", 500, 550, 5)
    assert plan.topic_fault("/fcp/leg_L4/position", 550) is None
    assert FaultPlan.from_json(plan.to_json()) == plan
    assert not FaultPlan() and plan


@pytest.mark.parametrize("faults, key, text", [
    ([{"t": 1.0, "fault": "kill", "node": "L11"}], "faults[0].node", "robot.segments is 10"),
    ([{"t": 1.0, "fault": "kill", "node": "L5"}, {"t": 1.2, "fault": "stop", "node": "L5", "duration_s": 1.0}],
     "faults[1]", "already out"),
    ([{"t": 1.0, "fault": "drop", "topic": "/fcp/leg_L4/state", "duration_s": 1.0}], "faults[0].topic",
     "not a topic a fault can be injected on"),
    ([{"t": 1.0, "fault": "kill", "node": "R2", "rejoin_after_s": 0.05}], "faults[0].rejoin_after_s",
     "at least 0.1 s"),
])
def test_a_bad_plan_names_the_file_and_the_entry(faults, key, text):
    with pytest.raises(ScenarioError) as err:
        plan_of(*faults)
    assert err.value.source == "t.yaml" and err.value.key == key and text in str(err.value)


def test_relays_skip_the_absent_leg():
    assert fore_relay(6, Side.LEFT) == (4, Side.LEFT)
    assert fore_relay(2, Side.LEFT) == (1, Side.RIGHT)            # behind an absent first leg
    assert fore_relay(1, Side.LEFT) is None
    assert rear_relay(4, Side.RIGHT, N) == (6, Side.RIGHT)
    assert rear_relay(9, Side.RIGHT, N) is None                   # behind an absent end leg: End line


def test_held_commands_hold_the_last_command_or_lift_a_lost_leg():
    last = LegCommand(tick=99, segment=5, side=Side.LEFT, desired_joint_angles=np.array([0.1, 0.2, -0.3]),
                      desired_tip_position=np.array([0.0, 0.4, 0.2]), mode=4, ik_clamped=False)
    held = held_command(CFG, 5, Side.LEFT, 100, last, for_good=False)
    assert held.tick == 100 and held.mode == HELD_MODE
    assert held.desired_joint_angles.tolist() == [0.1, 0.2, -0.3]
    lifted = held_command(CFG, 5, Side.LEFT, 100, last, for_good=True)
    assert 0 < lifted.desired_tip_position[2] < DEPTH             # clear of the ground under a level trunk
    assert DEPTH - lifted.desired_tip_position[2] >= 0.05
    geometry = kinematics.LegGeometry.from_robot(CFG.robot)
    assert not kinematics.inverse(geometry, lifted.desired_tip_position, Side.LEFT).clamped   # reachable


def test_fault_log_reports_each_fault():
    plan = plan_of({"t": 1.0, "fault": "kill", "node": "L5", "rejoin_after_s": 0.2},
                   {"t": 2.0, "fault": "drop", "topic": "/fcp/steering", "duration_s": 0.1})
    log = FaultLog(plan, DT)
    for _ in range(20):
        log.held("leg_L5", plan.outages[0])
    log.unplanned_out("leg_R3", 250, "no command")
    log.unplanned_held("leg_R3")
    log.unplanned_back("leg_R3", 252)
    out = log.summary(300)
    assert out[0] == {"node": "leg_L5", "fault": "kill", "origin": "faults[0]", "planned": True,
                      "tick_failed": 100, "t_failed_s": 1.0, "tick_rejoined": 120, "t_rejoined_s": 1.2,
                      "missed_ticks": 20, "commands_held": 20}
    assert out[1]["topic"] == "/fcp/steering" and (out[1]["tick_from"], out[1]["tick_to"]) == (200, 210)
    assert out[2]["planned"] is False and out[2]["tick_rejoined"] == 252 and out[2]["commands_held"] == 1


# ============================================================================ the join

def msgs(join, k):
    """Tagged stand-ins of what tick k reads from every source the join needs."""
    out = []
    for s in join.needs:
        out.append((s, k if s is Source.STEERING else k - 1))
    return out


def run_join(join, k, skip=()):
    """Offer every neighbour message of tick k (except senders in ``skip``) and the state."""
    for s, t in msgs(join, k):
        if k == 0 and s is not Source.STEERING:
            continue
        if s not in skip:
            join.offer(s, t, (s, t))
    return join.offer(Source.STATE, k, ("state", k))


def test_around_an_absent_fore_leg_the_join_reads_the_leg_in_front_of_it_and_never_waits():
    plan = plan_of({"t": 0.1, "fault": "stop", "node": "L5", "duration_s": 0.05})   # out 10..14
    join = TickJoin(CFG, 6, Side.LEFT, plan=plan)
    assert join.needs == (Source.FORE, Source.REAR, Source.PARTNER, Source.FORE2)
    assert join.senders[Source.FORE2] == (4, Side.LEFT)
    seen = {}
    for k in range(20):
        ready = run_join(join, k, skip=(Source.FORE,) if 11 <= k <= 15 else ())
        assert ready is not None and ready.tick == k, k           # nothing waits
        seen[k] = ready.inputs.fore
    assert seen[10] == (Source.FORE, 9)                           # L5's last message (stamped 9)
    assert all(seen[k] == (Source.FORE2, k - 1) for k in range(11, 16))   # L4's, stamps 10..14
    assert seen[16] == (Source.FORE, 15)                          # L5 is back
    assert join.planned == {"fore2": 5} and not join.late


def test_absent_partner_is_none_a_rear_relay_and_an_absent_operator_gives_the_latest_steering():
    plan = plan_of({"t": 0.1, "fault": "stop", "node": "R2", "duration_s": 0.05},
                   {"t": 0.1, "fault": "stop", "node": "operator", "duration_s": 0.05})
    partner = TickJoin(CFG, 2, Side.LEFT, plan=plan)              # R2 is its partner
    first = TickJoin(CFG, 1, Side.RIGHT, plan=plan)               # R2 is its rear leg; reads steering
    assert first.needs == (Source.REAR, Source.PARTNER, Source.STEERING, Source.REAR2)
    for k in range(18):
        ready = run_join(partner, k, skip=(Source.PARTNER,) if 11 <= k <= 15 else ())
        assert (ready.inputs.partner is None) == (11 <= k <= 15)
        skip = ((Source.REAR,) if 11 <= k <= 15 else ()) + ((Source.STEERING,) if 10 <= k <= 14 else ())
        ready = run_join(first, k, skip=skip)
        assert ready is not None
        if 11 <= k <= 15:
            assert ready.inputs.rear == (Source.REAR2, k - 1)     # R3's contact
        if 10 <= k <= 14:
            assert ready.inputs.steering == (Source.STEERING, 9)  # the latest before the outage
    assert ready.inputs.steering == (Source.STEERING, 17)


def test_dropped_and_delayed_topics_are_seen_by_plan():
    plan = plan_of({"t": 0.1, "fault": "drop", "topic": "/fcp/leg_L1/position", "duration_s": 0.03},
                   {"t": 0.1, "fault": "delay", "topic": "/fcp/leg_R2/in_mode_4", "duration_s": 0.03,
                    "delay_s": 0.02})
    join = TickJoin(CFG, 2, Side.LEFT, plan=plan)
    got = {}
    for k in range(16):
        got[k] = run_join(join, k).inputs
    assert [got[k].fore for k in (11, 12, 13)] == [(Source.FORE, 9)] * 3      # stamps 10..12 dropped
    assert got[14].fore == (Source.FORE, 13)
    assert [got[k].partner for k in (11, 12, 13)] == [(Source.PARTNER, 8), (Source.PARTNER, 9),
                                                      (Source.PARTNER, 10)]     # two ticks late
    assert got[14].partner == (Source.PARTNER, 13)


def test_a_leg_skips_its_own_outage_and_says_how_it_rejoins():
    plan = plan_of({"t": 0.05, "fault": "stop", "node": "L3", "duration_s": 0.05},
                   {"t": 0.2, "fault": "kill", "node": "L3", "rejoin_after_s": 0.1})
    join = TickJoin(CFG, 3, Side.LEFT, plan=plan)
    answered = {}
    for k in range(40):
        ready = run_join(join, k)
        if ready is not None:
            answered[k] = ready.rejoin
    assert sorted(answered) == [k for k in range(40) if not (5 <= k < 10 or 20 <= k < 30)]
    assert answered[10] == "resume" and answered[30] == "resume"   # the same join: a stopped process
    fresh = TickJoin(CFG, 3, Side.LEFT, plan=plan)                  # a restarted process
    for k in range(21, 33):
        ready = run_join(fresh, k)
        assert (ready is None) == (k < 30)
        if k == 30:
            assert ready.rejoin == "rebuild"


def test_a_silent_neighbour_stalls_a_leg_once_and_a_duplicate_is_refused():
    join = TickJoin(CFG, 2, Side.LEFT, deadline_s=1.0)
    for k in range(3):
        run_join(join, k)
    assert run_join(join, 3, skip=(Source.REAR,)) is None          # waits
    assert join.expire(100.0).tick == 3 and join.silent == {Source.REAR}
    assert run_join(join, 4, skip=(Source.REAR,)).replaced == (Source.REAR,)   # not waited for
    join.offer(Source.FORE, 4, "first")
    join.offer(Source.FORE, 4, "second")
    assert join.duplicates == {"fore": 1}
    ready = run_join(join, 5)                                      # the rear leg speaks again
    assert ready.inputs.fore == "first" and not join.silent


# ============================================================================ rejoin: rebuild

def state(segment, side, tip, contact, tick=500, probes=True):
    return LegState(tick=tick, segment=segment, side=side, joint_angles=np.zeros(3),
                    joint_velocities=np.zeros(3), tip_position=np.asarray(tip, dtype=float), contact=contact,
                    normal_force=20.0 if contact else 0.0, intersegment_yaw=0.0, intersegment_pitch=0.0,
                    trunk_position=np.array([1.0, 0.0, DEPTH]), trunk_orientation=IDENTITY,
                    probe_depths=np.full(3, DEPTH) if probes and segment == 1 else np.full(3, np.nan))


def point(side, x_back, z=DEPTH):
    return np.array([backward_sign(side) * x_back, GAIT.target_y_m, z])


def fore(segment, side, x_back, mode=Mode.STANCE, delta=0.008, from_segment=None, from_side=None):
    tip = point(side, x_back)
    return ForeLegPosition(tick=499, segment=segment - 1 if from_segment is None else from_segment,
                           side=side if from_side is None else from_side, mode=int(mode), tip_position=tip,
                           contact_point=tip.copy() if mode == Mode.STANCE else NAN3.copy(),
                           propulsion_distance=delta)


def inputs(segment, side, fore_msg=None, rear_count=7, partner_in=True, steering=None):
    rear = Contact(tick=499, segment=segment + 1, side=side, contact_count=rear_count) if segment < N else None
    return NeighbourInputs(fore=fore_msg, rear=rear,
                           partner=InMode4(tick=499, segment=segment, side=side.other, in_mode_4=partner_in,
                                           ready_to_leave=False),
                           steering=steering)


STEERING = Operator(CFG).steering(500)
IN_REACH = 2 * L - GAIT.control_area.lx_m / 2.0 + 0.05
#: where a leg that died in a mode is when it rejoins: the simulator held its joints
#: there (stance hold), so a leg that died in stance still stands, one that died lifting
#: off, at P_up or approaching is in the air (approaching: possibly already down)
DIED_IN = {
    Mode.LEAVING: ("air", lambda side: point(side, 0.1, DEPTH - 0.1)),
    Mode.MIDAIR: ("air", lambda side: modes.midair_point(GAIT, side)),
    Mode.APPROACHING: ("air", lambda side: point(side, -0.1, DEPTH - 0.03)),
    Mode.STANCE: ("ground", lambda side: point(side, 0.05)),
}


@pytest.mark.parametrize("side", list(Side))
@pytest.mark.parametrize("segment", [1, 5, N], ids=["first", "middle", "end"])
@pytest.mark.parametrize("died_in", list(DIED_IN), ids=lambda m: f"died_in_{int(m)}")
@pytest.mark.parametrize("fore_swinging", [False, True], ids=["fore_in_stance", "fore_swinging"])
def test_a_restarted_leg_rebuilds_its_automaton_from_what_it_observes_and_walks_on(
        segment, side, died_in, fore_swinging):
    where, tip_of = DIED_IN[died_in]
    contact = where == "ground"
    fore_msg = None if segment == 1 else fore(segment, side, IN_REACH,
                                              Mode.MIDAIR if fore_swinging else Mode.STANCE)
    obs = inputs(segment, side, fore_msg, steering=STEERING if segment == 1 else None)
    controller = LegController(CFG, segment, side)
    controller.rebuild(state(segment, side, tip_of(side), contact), obs)
    a = controller.automaton
    # what it rebuilt: contact -> stance; in the air -> approach the fore leg's contact point,
    # or wait at P_up while the fore leg swings; a first leg allocates a new point first
    if contact:
        expected = Mode.STANCE
    elif segment == 1 or fore_swinging:
        expected = Mode.MIDAIR
    else:
        expected = Mode.APPROACHING
    assert a.mode is expected
    assert a.rear_count_seen == (7 if segment < N else 0)         # the rear leg's landings taken as seen
    assert a.leave_count == a.partner_leave_count == 0
    if segment == 1 and not contact:
        assert a.p_new_odom is not None                          # allocated now
    if expected is Mode.APPROACHING:
        relayed = modes.new_contact_point(fore_msg.contact_point, 0.0, 0.0, side, CFG.robot.half_width_m,
                                          L, GAIT.relay_offset_radius_m)
        assert np.allclose(a.p_new, np.clip(relayed, *np.array([CFG_AREA.lower, CFG_AREA.upper])))
    # it walks on: the very tick of the rejoin runs; then, fed like a leg in a running
    # gait (fore in stance and in reach, the rear leg landing, the partner in stance, a
    # stance tip moving back as the body walks), it lands (again) and leaves stance
    # within a few hundred ticks
    landed = left = False
    tip = np.array(tip_of(side), dtype=float)
    rear = 7
    for k in range(500, 1100):
        on_ground = contact or a.mode is Mode.STANCE
        s = state(segment, side, tip, on_ground or (a.mode is Mode.APPROACHING and k % 50 == 49), tick=k)
        if k % 40 == 0:
            rear += 1                                               # the rear leg lands now and then
        inp = inputs(segment, side, None if segment == 1 else fore(segment, side, IN_REACH), rear_count=rear,
                     steering=STEERING if segment == 1 else None)
        before = a.mode
        command, _ = controller.step(s, inp)
        assert np.all(np.isfinite(command.desired_joint_angles))
        landed |= before is Mode.APPROACHING and a.mode is Mode.STANCE
        left |= before is Mode.STANCE and a.mode is Mode.LEAVING
        contact = a.mode is Mode.STANCE
        if contact:
            tip = tip + np.array([backward_sign(side) * 0.002, 0.0, 0.0])   # the body walks on
        if a.mode in (Mode.LEAVING, Mode.MIDAIR):
            tip = modes.midair_point(GAIT, side)                    # an ideal swing
        if segment == 1 and a.mode is Mode.MIDAIR:
            tip = a.p_new.copy()                                   # ... that reaches P_new_1 (in A_1)
        if landed and left:
            break
    assert left, f"never left stance (mode {a.mode})"
    assert landed or expected is Mode.STANCE and left


def test_a_stopped_leg_resumes_with_its_own_state_and_restarts_the_tie_break_counts():
    a = make_automaton(CFG, 3, Side.LEFT)
    a.mode, a.leave_count, a.partner_leave_count, a.contact_count = Mode.APPROACHING, 12, 11, 40
    a.on_rejoin()
    assert a.mode is Mode.APPROACHING and a.contact_count == 40
    assert a.leave_count == a.partner_leave_count == 0


# ============================================================================ absent neighbours

def test_a_fore_point_from_two_segments_ahead_lies_4r_back_and_is_kept_in_the_area():
    a = make_automaton(CFG, 6, Side.LEFT)
    far = fore(6, Side.LEFT, 0.25, from_segment=4)                # L4's, L5 absent
    s = state(6, Side.LEFT, modes.midair_point(GAIT, Side.LEFT), False)
    p = a._relayed(far, s, steps=1, offset=True)
    one = modes.new_contact_point(far.contact_point, 0.0, 0.0, Side.LEFT, CFG.robot.half_width_m, L,
                                  GAIT.relay_offset_radius_m)
    assert np.allclose(p, one)                                    # carried one segment back, 2R
    a.mode = Mode.MIDAIR
    a.step(s, inputs(6, Side.LEFT, far))
    assert a.mode is Mode.APPROACHING                              # L4's tip is in Area 1 of the absent L5
    two = modes.new_contact_point(one, 0.0, 0.0, Side.LEFT, CFG.robot.half_width_m, L, GAIT.relay_offset_radius_m)
    assert two[0] - far.contact_point[0] == pytest.approx(4 * GAIT.relay_offset_radius_m - 4 * L)
    assert np.allclose(a.p_new, np.clip(two, CFG_AREA.lower, CFG_AREA.upper))   # 4R back, in A_6


def test_behind_an_absent_first_leg_the_other_first_leg_is_mirrored():
    a = make_automaton(CFG, 2, Side.LEFT)
    other = fore(2, Side.LEFT, 0.25, from_segment=1, from_side=Side.RIGHT)
    other.contact_point[0] = -other.contact_point[0]              # a point of C_1^R
    other.tip_position[0] = -other.tip_position[0]
    s = state(2, Side.LEFT, modes.midair_point(GAIT, Side.LEFT), False)
    mirrored = a._relayed(other, s, steps=0, offset=True)
    assert np.allclose(mirrored, point(Side.LEFT, 0.25))


def test_behind_an_absent_first_leg_the_other_first_legs_delta_asymmetry_is_mirrored():
    """L1 lost: L2 reads R1's message, and takes the Delta_1 L1's tracker would have had
    (the speed part minus R1's asymmetry), so the two sides still steer the body."""
    s = state(2, Side.LEFT, point(Side.LEFT, 0.05), True)

    def delta_after(msg):
        a = make_automaton(CFG, 2, Side.LEFT)
        a.mode = Mode.STANCE
        a.step(s, inputs(2, Side.LEFT, msg))
        return a.propulsion_distance

    r1 = dataclasses.replace(fore(2, Side.LEFT, 0.25, delta=0.011, from_segment=1, from_side=Side.RIGHT),
                             speed_propulsion_distance=0.008)
    assert delta_after(r1) == pytest.approx(0.005)                  # 0.008 - (0.011 - 0.008)
    l1 = dataclasses.replace(r1, side=Side.LEFT)
    assert delta_after(l1) == 0.011                                 # the own side's fore leg: as it is
    strong = dataclasses.replace(r1, propulsion_distance=0.020)
    assert delta_after(strong) == 0.0                               # never a backward push
    unknown = dataclasses.replace(r1, speed_propulsion_distance=float("nan"))
    assert delta_after(unknown) == 0.011                            # no speed part: nothing to mirror about


def test_a_contact_count_from_another_leg_or_gone_down_is_a_new_baseline_not_a_landing():
    a = make_automaton(CFG, 4, Side.LEFT)
    s = state(4, Side.LEFT, point(Side.LEFT, 0.05), True)
    a.rear_count_seen = 30
    relayed = Contact(tick=1, segment=6, side=Side.LEFT, contact_count=55)     # L6 for an absent L5
    a.step(s, NeighbourInputs(fore=fore(4, Side.LEFT, IN_REACH), rear=relayed))
    assert a.mode is Mode.STANCE and a.rear_count_seen == 55 and a.rear_from == (6, Side.LEFT)
    restarted = Contact(tick=2, segment=5, side=Side.LEFT, contact_count=0)    # L5 back, rebuilt
    a.step(s, NeighbourInputs(fore=fore(4, Side.LEFT, IN_REACH), rear=restarted))
    assert a.mode is Mode.STANCE and a.rear_count_seen == 0
    landed = Contact(tick=3, segment=5, side=Side.LEFT, contact_count=1)
    events = a._events(s, NeighbourInputs(rear=landed))
    assert any(e.value == "Contact" for e in events)


def test_without_a_rear_leg_a_middle_leg_leaves_at_the_end_line():
    a = make_automaton(CFG, 9, Side.RIGHT)                        # R10 lost: no rear leg at all
    behind = point(Side.RIGHT, GAIT.end_line_x_m + 0.01)
    front = point(Side.RIGHT, 0.0)
    assert a._events(state(9, Side.RIGHT, front, True), NeighbourInputs())[0].value == "Touchdown"
    assert [e.value for e in a._events(state(9, Side.RIGHT, behind, True), NeighbourInputs())] == \
        ["Contact", "Touchdown"]


def test_the_tie_break_cannot_deadlock_when_the_counts_disagree():
    cfg = replace_flat(CFG, {"gait.lift_when_fore_ready": False})
    legs = {side: make_automaton(cfg, 3, side) for side in Side}
    # after a rejoin: L3 counts itself 0/0, R3 thinks L3 left fewer times than it did
    legs[Side.RIGHT].leave_count, legs[Side.RIGHT].partner_leave_count = 9, 4
    first_with_priority = next(side for side, a in legs.items() if a.priority)
    legs[first_with_priority.other].leave_count = 0
    out = {side: InMode4(tick=0, segment=3, side=side, in_mode_4=True, ready_to_leave=False) for side in Side}
    left = {}
    for k in range(20):
        for side, a in legs.items():
            s = state(3, side, point(side, 0.05), True, tick=k)
            inp = NeighbourInputs(fore=fore(3, side, IN_REACH),
                                  rear=Contact(tick=k, segment=4, side=side, contact_count=1), partner=out[side.other])
            r = a.step(s, inp)
            out[side] = r.in_mode_4
            if a.mode is Mode.LEAVING and side not in left:
                left[side] = k
        if left:
            break
    assert len(left) == 1, left                                    # exactly one leaves ...
    assert left[next(iter(left))] <= TIE_BREAK_TICKS + 3           # ... within a few ticks


# ============================================================================ what subscribers accept

def test_the_checks_refuse_what_must_not_be_used():
    lower, upper = CFG.robot.joint_lower_rad, CFG.robot.joint_upper_rad
    good = LegCommand(tick=5, segment=3, side=Side.LEFT, desired_joint_angles=np.array([0.0, 0.5, -1.0]),
                      desired_tip_position=np.array([0.0, 0.4, 0.2]), mode=4, ik_clamped=False)
    assert check_leg_command(good, 3, Side.LEFT, lower, upper) is None
    bad = [(dict(desired_joint_angles=np.array([np.nan, 0.5, -1.0])), "non-finite target"),
           (dict(desired_joint_angles=np.array([0.0, 9.0, -1.0])), "joint target out of range"),
           (dict(segment=4), "wrong leg id"), (dict(mode=9), "unknown mode"),
           (dict(kd=-1.0), "bad motor damping"), (dict(kd=math.inf), "bad motor damping")]
    for change, reason in bad:
        assert check_leg_command(dataclasses.replace(good, **change), 3, Side.LEFT, lower, upper) == reason
    for kd in (math.nan, 0.0, 7.0):                   # NaN: the simulator's gait.kd
        assert check_leg_command(dataclasses.replace(good, kd=kd), 3, Side.LEFT, lower, upper) is None
    assert check_stamp(5, 50_000_000, 10_000_000) is None and check_stamp(5, 0, 10_000_000)
    s = state(3, Side.LEFT, point(Side.LEFT, 0.0), True)
    assert check_leg_state(s, 3, Side.LEFT) is None               # NaN probe depths are fine
    assert check_leg_state(s, 3, Side.RIGHT) == "state not for this leg"
    f = fore(4, Side.LEFT, 0.1)
    assert check_fore_position(f, (3, Side.LEFT)) is None
    f.contact_point[1] = np.inf
    assert check_fore_position(f, (3, Side.LEFT)) == "non-finite contact point"
    assert check_fore_position(fore(4, Side.LEFT, 0.1), (2, Side.LEFT)).startswith("from leg L3")
    swinging = fore(4, Side.LEFT, 0.1, Mode.MIDAIR)               # NaN contact point outside stance: fine
    assert check_fore_position(swinging, (3, Side.LEFT)) is None
    assert check_steering(STEERING) is None
    assert STEERING.command is Command.FORWARD


@pytest.mark.parametrize("velocities, accepted", [
    ((0.1, -0.2, 0.3), True),
    ((1e308, 1e308, 0.0), True),          # finite, though their sum overflows a float
    ((np.nan, 0.0, 0.0), False),
    ((np.inf, 0.0, 0.0), False),
    ((-np.inf, np.inf, 0.0), False),      # the infinities would cancel in a sum
    ((1e308, 1e308, -np.inf), False),
])
def test_a_state_is_refused_iff_a_value_is_not_finite(velocities, accepted):
    s = state(3, Side.LEFT, point(Side.LEFT, 0.0), True)
    for values in (np.array(velocities), tuple(velocities)):
        s = dataclasses.replace(s, joint_velocities=values)
        assert (check_leg_state(s, 3, Side.LEFT) is None) is accepted
        assert (check_leg_state(dataclasses.replace(s, joint_velocities=np.zeros(3), normal_force=velocities[0]),
                                3, Side.LEFT) is None) is bool(np.isfinite(velocities[0]))


def test_refusals_are_counted_and_warned_once_per_reason_and_second():
    lines = []
    r = Rejections(lines.append)
    for i in range(100):
        r.refuse("command", "wrong leg id", now=i * 0.01)
    r.refuse("state", "non-finite state", now=0.5)
    r.refuse("command", "wrong leg id", now=1.2)
    assert r.counts == {"command: wrong leg id": 101, "state: non-finite state": 1} and r.total == 102
    assert len(lines) == 3 and "99 more" in lines[-1]
