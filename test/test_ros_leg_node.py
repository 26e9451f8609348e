"""The leg node's lockstep: buffered by tick, independent of arrival order, bit-identical
to the direct layout, and a late neighbour replaced by its latest message after the
deadline (warned once); with messages on change, it waits only for what its state
announces and publishes Contact and In-Mode-4 when they change.

A reference run of the direct loop (the kinematic plant: no PyBullet, fast) gives the
states every leg saw and the messages every leg sent, tick by tick.  One LegNode is fed
the messages of its state and its neighbours through its subscription callbacks in
several orders -- neighbours of tick k before the state of tick k, after it, in
reverse -- and must publish the very commands the direct loop computed: every message
every tick on topics of their own (``sim.lockstep_messages: every_tick``,
``sim.fore_position: topic``), or only the messages the direct loop's outboxes sent, with
the states announcing them and the fore position in the fore leg's command (on_change,
in_command: the defaults).
"""
from __future__ import annotations

import copy
import random
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

from fcp_gait_ros.core.config import load_config  # noqa: E402
from fcp_gait_ros.core.frames import Side  # noqa: E402
from fcp_gait_ros.core.lockstep import DirectLoop, leg_index  # noqa: E402
from fcp_gait_ros.core.messages import Command  # noqa: E402
from fcp_gait_ros.harness.kinematic_plant import KinematicPlant  # noqa: E402

TICKS = 60
#: the reference runs longer: the first Contact and In-Mode-4 changes come after 250 ticks
#: (the tail legs), what the on-change test needs
REFERENCE_TICKS = 400


@pytest.fixture(scope="module")
def reference():
    """states[k][j], commands[k][j], outputs[k][j], steering[k] of a direct run."""
    cfg = load_config()
    plant = KinematicPlant(cfg)
    loop = DirectLoop(cfg, plant, [(0, Command.FORWARD), (25, Command.LEFT)], observers=[])
    rec = {"states": [], "commands": [], "outputs": [], "steering": [], "published": []}

    def observe(k, states, commands):
        rec["states"].append(copy.deepcopy(list(states)))
        rec["commands"].append(copy.deepcopy(list(commands)))
        rec["steering"].append(copy.deepcopy(loop.operator.steering(k)))
    loop.observers.append(observe)
    for _ in range(REFERENCE_TICKS):
        loop.step()
        rec["outputs"].append(copy.deepcopy(list(loop.previous)))
        rec["published"].append([o.published for o in loop.outboxes])
    assert loop.on_change
    return cfg, rec


class _Capture:
    """Stands in for a publisher: keeps each message, decoded by rclpy (not by our codec)."""

    def __init__(self, name, order, msg_type):
        self.name, self.order, self.got, self.type = name, order, [], msg_type
        self.raw = []

    def publish(self, data):
        import rclpy_messages as cv  # the rclpy reference (not our codec)
        from rclpy.serialization import deserialize_message
        assert isinstance(data, bytes)
        self.raw.append(data)
        self.got.append(cv.from_msg(deserialize_message(data, self.type)))
        self.order.append(self.name)

    def get_subscription_count(self):
        return 1


EVERY_TICK = ("-p", "sim.lockstep_messages:=every_tick", "-p", "sim.fore_position:=topic")


def _make(cfg, leg, rclpy_context, extra_args=EVERY_TICK):
    from fcp_gait_ros.ros.leg_node import LegNode
    node = LegNode(leg, context=rclpy_context, cli_args=["--ros-args", *extra_args] if extra_args else None)
    caps = {}
    order = caps["order"] = []
    from fcp_gait_msgs import msg as m
    types = {"pub_command": m.LegCommand, "pub_in_mode_4": m.InMode4, "pub_position": m.ForeLegPosition,
             "pub_contact": m.Contact}
    for attr, t in types.items():
        if getattr(node, attr) is not None:
            caps[attr] = _Capture(attr, order, t)
            setattr(node, attr, caps[attr])
    return node, caps


def _feed_msgs(cfg, rec, segment, side, k):
    """The messages leg (segment, side) receives for tick k: (kind, serialized bytes), as
    rclpy serializes them (the subscriptions are raw)."""
    import rclpy_messages as cv  # the rclpy reference (not our codec)
    st = cv.StampMaker(cfg.sim.control_dt_s)
    n = cfg.robot.segments
    out = [("state", cv.to_msg(rec["states"][k][leg_index(segment, side)], st))]
    if k >= 1:
        prev = rec["outputs"][k - 1]
        if segment > 1:
            out.append(("fore", cv.to_msg(prev[leg_index(segment - 1, side)].fore_position, st)))
        if segment < n:
            out.append(("rear", cv.to_msg(prev[leg_index(segment + 1, side)].contact, st)))
        out.append(("partner", cv.to_msg(prev[leg_index(segment, side.other)].in_mode_4, st)))
    if segment == 1:
        out.append(("steering", cv.to_msg(rec["steering"][k], st)))
    from rclpy.serialization import serialize_message
    return [(kind, serialize_message(msg)) for kind, msg in out]


def _deliver(node, kind, msg):
    {"state": node._on_state, "fore": node._on_fore, "rear": node._on_rear,
     "partner": node._on_partner, "steering": node._on_steering}[kind](msg)


def _same_command(a, b):
    assert (a.tick, a.segment, a.side, a.mode, a.ik_clamped) == (b.tick, b.segment, b.side, b.mode, b.ik_clamped)
    assert np.asarray(a.desired_joint_angles).tobytes() == np.asarray(b.desired_joint_angles).tobytes()
    assert np.asarray(a.desired_tip_position).tobytes() == np.asarray(b.desired_tip_position).tobytes()


@pytest.mark.parametrize("leg", ["L1", "R3", "L10"])
@pytest.mark.parametrize("order", ["natural", "neighbours_first", "shuffled_ahead"])
def test_commands_equal_direct_layout_in_any_arrival_order(reference, rclpy_context, leg, order):
    cfg, rec = reference
    from fcp_gait_ros.ros.topics import parse_leg_name
    segment, side = parse_leg_name(leg)
    node, caps = _make(cfg, leg, rclpy_context)
    rng = random.Random(7)
    try:
        for k in range(TICKS):
            msgs = _feed_msgs(cfg, rec, segment, side, k)
            if order == "natural":
                batch = msgs
            elif order == "neighbours_first":
                batch = msgs[1:] + msgs[:1]
            else:
                # the neighbours run a tick ahead: their messages needed at tick k+1 (their
                # outputs of tick k) arrive before, or mixed with, this leg's state k
                if k == 0:
                    for kind, msg in msgs[1:]:
                        _deliver(node, kind, msg)
                ahead = _feed_msgs(cfg, rec, segment, side, k + 1)[1:] if k + 1 < TICKS else []
                batch = list(ahead)
                rng.shuffle(batch)
                batch.insert(rng.randrange(len(batch) + 1), msgs[0])
            for kind, msg in batch:
                _deliver(node, kind, msg)
        got = caps["pub_command"].got
        assert [c.tick for c in got] == list(range(TICKS))
        for k in range(TICKS):
            _same_command(got[k], rec["commands"][k][leg_index(segment, side)])
        # and the neighbour messages it sent are the direct layout's outputs
        for k in range(TICKS):
            ref = rec["outputs"][k][leg_index(segment, side)]
            mine = caps["pub_in_mode_4"].got[k]
            assert (mine.tick, mine.in_mode_4, mine.ready_to_leave) == (ref.in_mode_4.tick, ref.in_mode_4.in_mode_4,
                                                                       ref.in_mode_4.ready_to_leave)
            if "pub_position" in caps:
                p = caps["pub_position"].got[k]
                assert p.tick == k and p.mode == ref.fore_position.mode
                assert np.asarray(p.contact_point).tobytes() == np.asarray(ref.fore_position.contact_point).tobytes()
                assert p.propulsion_distance == ref.fore_position.propulsion_distance
            if "pub_contact" in caps:
                assert caps["pub_contact"].got[k].contact_count == ref.contact.contact_count
        assert not node.late_neighbours
    finally:
        node.destroy()


def test_waits_for_the_neighbours_of_the_previous_tick(reference, rclpy_context):
    cfg, rec = reference
    node, caps = _make(cfg, "R3", rclpy_context)
    try:
        for kind, msg in _feed_msgs(cfg, rec, 3, Side.RIGHT, 0):
            _deliver(node, kind, msg)
        assert len(caps["pub_command"].got) == 1          # tick 0 needs no neighbour message
        msgs = dict(_feed_msgs(cfg, rec, 3, Side.RIGHT, 1))
        _deliver(node, "state", msgs["state"])
        _deliver(node, "fore", msgs["fore"])
        _deliver(node, "rear", msgs["rear"])
        assert len(caps["pub_command"].got) == 1          # partner of tick 0 still missing
        _deliver(node, "partner", msgs["partner"])      # ... here it is: tick 1 is answered
        assert len(caps["pub_command"].got) == 2
        for kind in ("state", "fore", "rear", "partner"):  # duplicates of an old tick change nothing
            _deliver(node, kind, msgs[kind])
        assert len(caps["pub_command"].got) == 2
        _same_command(caps["pub_command"].got[1], rec["commands"][1][leg_index(3, Side.RIGHT)])
        # each tick: the command first (the simulator waits for it), then the neighbour messages
        assert caps["order"] == ["pub_command", "pub_in_mode_4", "pub_position", "pub_contact"] * 2
    finally:
        node.destroy()


def test_late_neighbour_replaced_after_deadline_and_warned_once(reference, rclpy_context, capfd):
    cfg, rec = reference
    from fcp_gait_ros.ros.common import make_executor
    node, caps = _make(cfg, "L2", rclpy_context, ["-p", "sim.neighbour_deadline_s:=0.1", *EVERY_TICK])
    ex = make_executor(rclpy_context)
    ex.add_node(node.node)
    try:
        for k in range(4):
            msgs = _feed_msgs(cfg, rec, 2, Side.LEFT, k)
            for kind, msg in msgs:
                if kind == "partner" and k >= 2:
                    continue                      # leg R2 falls silent after tick 0
                _deliver(node, kind, msg)
            end = time.monotonic() + 0.5
            while len(caps["pub_command"].got) <= k and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)
            assert len(caps["pub_command"].got) == k + 1, f"tick {k} not answered after the deadline"
        assert node.late_neighbours == {"partner": 2}
        err = capfd.readouterr().err
        assert err.count("no partner message") == 1 and "leg_R2" in err
    finally:
        ex.shutdown()
        node.destroy()


def _feed_on_change(cfg, rec, segment, side, k):
    """What leg (segment, side) receives for tick k with messages on change: its state with
    the Announce the simulator relays, the fore leg's command of k-1 carrying its position,
    and the rear Contact and partner In-Mode-4 of k-1 only if the direct loop's outboxes
    sent them after tick k-1."""
    import rclpy_messages as cv
    from rclpy.serialization import serialize_message

    from fcp_gait_ros.core.tickjoin import Announce, announce_for
    st = cv.StampMaker(cfg.sim.control_dt_s)
    n = cfg.robot.segments
    if k == 0:
        a = Announce()
    else:
        pub = rec["published"][k - 1]
        a = announce_for(segment, side, n, lambda i, s: pub[leg_index(i, s)])
    state = cv.to_msg(rec["states"][k][leg_index(segment, side)], st)
    state.rear_contact_tick, state.partner_in_mode_4_tick = a.rear_contact_tick, a.partner_in_mode_4_tick
    out = [("state", state)]
    if k >= 1:
        prev, pub = rec["outputs"][k - 1], rec["published"][k - 1]
        if segment > 1:
            f = leg_index(segment - 1, side)
            out.append(("fore", cv.command_carrying(rec["commands"][k - 1][f], prev[f].fore_position, st, pub[f])))
        if segment < n and pub[leg_index(segment + 1, side)].contact_tick == k - 1:
            out.append(("rear", cv.to_msg(prev[leg_index(segment + 1, side)].contact, st)))
        if pub[leg_index(segment, side.other)].in_mode_4_tick == k - 1:
            out.append(("partner", cv.to_msg(prev[leg_index(segment, side.other)].in_mode_4, st)))
    if segment == 1:
        out.append(("steering", cv.to_msg(rec["steering"][k], st)))
    return [(kind, serialize_message(msg)) for kind, msg in out]


@pytest.mark.parametrize("leg", ["L1", "R9", "L10"])
@pytest.mark.parametrize("order", ["natural", "shuffled_ahead"])
def test_on_change_commands_equal_direct_layout_and_only_changes_go_out(reference, rclpy_context, leg, order):
    cfg, rec = reference
    import rclpy_messages as cv
    from rclpy.serialization import deserialize_message

    from fcp_gait_msgs.msg import LegCommand as RosCommand
    from fcp_gait_ros.ros import cdr
    from fcp_gait_ros.ros.topics import parse_leg_name
    segment, side = parse_leg_name(leg)
    j = leg_index(segment, side)
    node, caps = _make(cfg, leg, rclpy_context, extra_args=())
    assert node.on_change and node.carried and "pub_position" not in caps
    rng = random.Random(11)
    try:
        for k in range(REFERENCE_TICKS):
            msgs = _feed_on_change(cfg, rec, segment, side, k)
            if order == "natural":
                batch = msgs
            else:
                if k == 0:
                    for kind, msg in msgs[1:]:
                        _deliver(node, kind, msg)
                batch = _feed_on_change(cfg, rec, segment, side, k + 1)[1:] if k + 1 < REFERENCE_TICKS else []
                rng.shuffle(batch)
                batch.insert(rng.randrange(len(batch) + 1), msgs[0])
            for kind, msg in batch:
                _deliver(node, kind, msg)
        got = caps["pub_command"].got
        assert [c.tick for c in got] == list(range(REFERENCE_TICKS))
        for k in range(REFERENCE_TICKS):
            _same_command(got[k], rec["commands"][k][j])
            assert cdr.decode_command_published(caps["pub_command"].raw[k])[1] == rec["published"][k][j]
            # the position the rear leg reads out of the command, as rclpy reads it
            carried = cv.carried_of(deserialize_message(caps["pub_command"].raw[k], RosCommand))
            ref = rec["outputs"][k][j].fore_position
            assert (carried.tick, carried.mode) == (ref.tick, ref.mode)
            for name in cv.CARRIED:
                assert np.asarray(getattr(carried, name)).tobytes() == np.asarray(getattr(ref, name)).tobytes(), name
        # In-Mode-4 and Contact went out exactly at the ticks the direct loop sent them
        sent_m4 = [k for k in range(REFERENCE_TICKS) if rec["published"][k][j].in_mode_4_tick == k]
        assert [m.tick for m in caps["pub_in_mode_4"].got] == sent_m4 and len(sent_m4) < REFERENCE_TICKS // 2
        # (the reference has changes to send: some leg lifts off and lands in these ticks)
        assert any(p.in_mode_4_tick > 0 for p in rec["published"][-1])
        assert any(p.contact_tick > 0 for p in rec["published"][-1])
        if "pub_contact" in caps:
            sent_c = [k for k in range(REFERENCE_TICKS) if rec["published"][k][j].contact_tick == k]
            assert [m.tick for m in caps["pub_contact"].got] == sent_c and len(sent_c) < REFERENCE_TICKS // 4
        assert not node.late_neighbours
    finally:
        node.destroy()


def test_a_broken_fore_command_is_refused_whole_by_the_rear_leg(reference, rclpy_context):
    """With the position in the command, a fore leg's LegCommand that the simulator would
    refuse (a non-finite or out-of-range target, another leg's id) is refused by its rear
    leg too, though the position it carries is well-formed: one message, one verdict."""
    import rclpy_messages as cv
    from rclpy.serialization import serialize_message
    cfg, rec = reference
    node, caps = _make(cfg, "L3", rclpy_context, extra_args=())
    st = cv.StampMaker(cfg.sim.control_dt_s)
    f = leg_index(2, Side.LEFT)
    try:
        for change, reason in ((dict(desired_joint_angles=np.array([np.nan, 0.5, -1.0])), "non-finite target"),
                               (dict(desired_joint_angles=np.array([0.0, 9.0, -1.0])), "joint target out of range"),
                               (dict(segment=4), "wrong leg id")):
            command = copy.deepcopy(rec["commands"][0][f])
            for k, v in change.items():
                setattr(command, k, v)
            fore = copy.deepcopy(rec["outputs"][0][f].fore_position)
            fore.segment = command.segment
            _deliver(node, "fore", serialize_message(cv.command_carrying(command, fore, st)))
            assert node.rejected.get(f"fore: {reason}") == 1, node.rejected
        # the fore leg's real command of tick 0 is then taken: tick 1 is computed from it
        for kind, msg in _feed_on_change(cfg, rec, 3, Side.LEFT, 0) + _feed_on_change(cfg, rec, 3, Side.LEFT, 1):
            _deliver(node, kind, msg)
        got = caps["pub_command"].got
        assert [c.tick for c in got] == [0, 1]
        _same_command(got[1], rec["commands"][1][leg_index(3, Side.LEFT)])
    finally:
        node.destroy()
