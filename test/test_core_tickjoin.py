"""The tick join alone (core/tickjoin.py): tick k is computed from the state of tick k, the
neighbours' messages stamped k-1 and, for the first legs, the steering stamped k --
whatever order they arrive in; stale messages and duplicates change nothing; a neighbour
missing at the deadline is replaced by its latest message, counted per neighbour.

The join does not look into the messages, so the tests offer small tagged values and
check which ones come out.  Time is the test's own number; the join never reads a clock.
"""
from __future__ import annotations

import itertools
import random
from typing import NamedTuple

import pytest

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.controller import initial_outputs
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.tickjoin import DEADLINE_TOLERANCE, Source, TickJoin

SEGMENTS = 4
CFG = load_config(overrides={"robot.segments": SEGMENTS})
DEADLINE = 1.0
MIDDLE, FIRST, END = (2, Side.LEFT), (1, Side.RIGHT), (SEGMENTS, Side.LEFT)


class Msg(NamedTuple):
    source: Source
    tick: int
    copy: int = 0          # tells duplicates apart


def join_of(leg=MIDDLE) -> TickJoin:
    return TickJoin(CFG, *leg, deadline_s=DEADLINE)


def messages(join: TickJoin, k: int) -> list[Msg]:
    """Everything tick k needs: the state of k, the neighbours of k-1, the steering of k
    (tick 0's neighbours are the join's own "tick -1" messages)."""
    out = [Msg(Source.STATE, k)]
    for s in join.needs:
        if s is Source.STEERING:
            out.append(Msg(s, k))
        elif k > 0:
            out.append(Msg(s, k - 1))
    return out


def offer_all(join: TickJoin, msgs, now=0.0):
    return [r for m in msgs if (r := join.offer(m.source, m.tick, m, now=now)) is not None]


def used(ready) -> dict[Source, Msg]:
    i = ready.inputs
    return {s: v for s, v in ((Source.FORE, i.fore), (Source.REAR, i.rear), (Source.PARTNER, i.partner),
                              (Source.STEERING, i.steering)) if v is not None}


def expect_inputs_of(join, ready, k):
    assert ready.tick == k and ready.state == Msg(Source.STATE, k) and ready.replaced == ()
    got = used(ready)
    assert set(got) == set(join.needs)
    for s, m in got.items():
        if k == 0 and s is not Source.STEERING:
            continue
        assert m == Msg(s, TickJoin.wanted_tick(s, k))


# ----------------------------------------------------------------------------- who needs what

def test_each_role_needs_exactly_its_neighbours():
    assert join_of(FIRST).needs == (Source.REAR, Source.PARTNER, Source.STEERING)
    assert join_of(MIDDLE).needs == (Source.FORE, Source.REAR, Source.PARTNER)
    assert join_of(END).needs == (Source.FORE, Source.PARTNER)
    with pytest.raises(ValueError, match="no rear neighbour"):
        join_of(END).offer(Source.REAR, 0, Msg(Source.REAR, 0))
    with pytest.raises(ValueError, match="no steering neighbour"):
        join_of(MIDDLE).offer(Source.STEERING, 0, Msg(Source.STEERING, 0))


def test_tick_0_reads_the_initial_messages_without_waiting():
    join = join_of(MIDDLE)
    ready = join.offer(Source.STATE, 0, "s0")
    assert ready is not None and ready.tick == 0 and ready.state == "s0"
    seg, side = MIDDLE
    fore, want = ready.inputs.fore, initial_outputs(CFG, seg - 1, side).fore_position
    assert (fore.tick, fore.segment, fore.side, fore.mode) == (-1, seg - 1, side, 4)
    assert fore.contact_point.tobytes() == want.contact_point.tobytes()
    assert fore.propulsion_distance == want.propulsion_distance
    assert ready.inputs.rear == initial_outputs(CFG, seg + 1, side).contact
    assert ready.inputs.partner == initial_outputs(CFG, seg, side.other).in_mode_4
    assert ready.inputs.steering is None
    # a first leg still waits for the steering of tick 0
    first = join_of(FIRST)
    assert first.offer(Source.STATE, 0, "s0") is None and first.missing() == [Source.STEERING]
    assert first.offer(Source.STEERING, 0, "go").inputs.steering == "go"


# ----------------------------------------------------------------------------- arrival orders

@pytest.mark.parametrize("leg", [FIRST, MIDDLE, END])
@pytest.mark.parametrize("order", ["state_first", "state_last", "shuffled"])
def test_each_tick_uses_the_messages_of_the_tick_before_in_any_order(leg, order):
    join, rng = join_of(leg), random.Random(3)
    for k in range(30):
        msgs = messages(join, k)
        if order == "state_last":
            msgs = msgs[1:] + msgs[:1]
        elif order == "shuffled":
            rng.shuffle(msgs)
        ready = offer_all(join, msgs)
        assert len(ready) == 1
        expect_inputs_of(join, ready[0], k)
    assert join.ticks_done == 30 and join.next_tick == 30 and not join.late and not join.waiting


@pytest.mark.parametrize("leg", [FIRST, MIDDLE, END])
def test_neighbours_a_tick_ahead_are_kept_for_the_next_tick(leg):
    """The neighbours have computed tick k already: their messages for tick k+1 arrive
    before (or mixed with) this leg's state of tick k, and must not be taken for tick k."""
    join, rng = join_of(leg), random.Random(11)
    offer_all(join, messages(join, 0)[1:])                  # the first legs' steering of 0
    for k in range(30):
        ahead = messages(join, k + 1)[1:]
        batch = [Msg(Source.STATE, k)] + [m for m in ahead if m.source is not Source.STEERING]
        steering_now = [m for m in messages(join, k)[1:] if m.source is Source.STEERING]
        batch += steering_now if k > 0 else []
        rng.shuffle(batch)
        ready = offer_all(join, batch)
        assert len(ready) == 1
        expect_inputs_of(join, ready[0], k)


def test_waits_until_the_last_neighbour_of_the_tick_before_arrives():
    join = join_of(MIDDLE)
    offer_all(join, messages(join, 0))
    assert join.offer(Source.STATE, 1, Msg(Source.STATE, 1), now=5.0) is None
    assert join.waiting and join.waiting_since == 5.0
    assert join.missing() == [Source.FORE, Source.REAR, Source.PARTNER]
    assert join.offer(Source.FORE, 0, Msg(Source.FORE, 0), now=5.1) is None
    assert join.offer(Source.PARTNER, 1, Msg(Source.PARTNER, 1), now=5.2) is None   # ahead: no help
    assert join.missing() == [Source.REAR, Source.PARTNER]
    assert join.offer(Source.REAR, 0, Msg(Source.REAR, 0), now=5.3) is None
    ready = join.offer(Source.PARTNER, 0, Msg(Source.PARTNER, 0), now=5.4)
    expect_inputs_of(join, ready, 1)
    assert not join.waiting and join.waiting_since is None
    # the partner's message of tick 1, received early, serves tick 2
    offer_all(join, [Msg(Source.FORE, 1), Msg(Source.REAR, 1)])
    expect_inputs_of(join, join.offer(Source.STATE, 2, Msg(Source.STATE, 2)), 2)


# ----------------------------------------------------------------------------- duplicates, stale

def test_duplicates_and_stale_messages_change_nothing():
    join = join_of(MIDDLE)
    for k in range(3):
        offer_all(join, messages(join, k))
    assert join.next_tick == 3
    # the state of an answered tick again, and the neighbours of tick 1 (used by tick 2)
    for m in messages(join, 2):
        assert not join.wants(m.source, m.tick)
        assert join.offer(m.source, m.tick, m._replace(copy=1)) is None
    assert join.ticks_done == 3 and not join.waiting
    # a second message of one source and tick (a duplicate) is refused and counted: the
    # first one stays; tick 3 is answered once, from the first tick-2 messages
    for m in messages(join, 3)[1:]:
        join.offer(m.source, m.tick, m)
        join.offer(m.source, m.tick, m._replace(copy=1))
    assert join.duplicates == {s.label: 1 for s in join.needs}
    ready = join.offer(Source.STATE, 3, Msg(Source.STATE, 3))
    expect_inputs_of(join, ready, 3)
    assert join.offer(Source.STATE, 3, Msg(Source.STATE, 3, copy=1)) is None
    assert join.ticks_done == 4


def test_of_several_waiting_states_the_newest_is_answered_and_the_older_never():
    join = join_of(MIDDLE)
    offer_all(join, messages(join, 0))
    assert join.offer(Source.STATE, 1, Msg(Source.STATE, 1)) is None
    assert join.offer(Source.STATE, 2, Msg(Source.STATE, 2)) is None     # the plant went on
    ready = offer_all(join, messages(join, 2)[1:])                     # tick 1's messages
    assert [r.tick for r in ready] == [2] and ready[0].state == Msg(Source.STATE, 2)
    assert not join.wants(Source.STATE, 1) and join.offer(Source.STATE, 1, "again") is None
    # nothing of tick 1 is left behind: the next tick's neighbours wait for its state only
    assert offer_all(join, messages(join, 3)[1:]) == []
    assert not join.waiting and join.missing() == []
    expect_inputs_of(join, join.offer(Source.STATE, 3, Msg(Source.STATE, 3)), 3)


# ----------------------------------------------------------------------------- the deadline

def test_a_missing_neighbour_is_replaced_by_its_latest_message_after_the_deadline():
    join = join_of(MIDDLE)
    for k in range(3):
        offer_all(join, messages(join, k))
    # tick 3: the partner (silent since its message of tick 1) does not send tick 2's
    msgs = [m for m in messages(join, 3) if m.source is not Source.PARTNER]
    assert offer_all(join, msgs, now=10.0) == []
    assert join.waiting and join.missing() == [Source.PARTNER]
    assert join.expire(10.0 + 0.5 * DEADLINE) is None                   # not yet
    assert join.expire(10.0 + DEADLINE * DEADLINE_TOLERANCE * 0.99) is None
    ready = join.expire(10.0 + DEADLINE)
    assert ready is not None and ready.tick == 3 and ready.replaced == (Source.PARTNER,)
    assert ready.inputs.partner == Msg(Source.PARTNER, 1)               # the latest it sent
    assert ready.inputs.fore == Msg(Source.FORE, 2) and ready.inputs.rear == Msg(Source.REAR, 2)
    assert join.late == {"partner": 1} and not join.waiting
    # its late message of tick 2 arrives now: too late, dropped
    assert not join.wants(Source.PARTNER, 2)
    assert join.offer(Source.PARTNER, 2, Msg(Source.PARTNER, 2)) is None
    # still silent at tick 4: it is not waited for again (a dead neighbour stalls a leg
    # once, not every tick); the latest is still tick 1's; counted again
    assert join.silent == {Source.PARTNER}
    ready = offer_all(join, [m for m in messages(join, 4) if m.source is not Source.PARTNER], now=20.0)
    assert [r.tick for r in ready] == [4] and ready[0].replaced == (Source.PARTNER,)
    assert ready[0].inputs.partner == Msg(Source.PARTNER, 1) and join.late == {"partner": 2}
    # it speaks again (its message before the state: a silent neighbour's message is used
    # when it is there in time): no stand-in any more, and waited for again
    ready = offer_all(join, messages(join, 5)[::-1])
    expect_inputs_of(join, ready[0], 5)
    assert join.late == {"partner": 2} and not join.silent
    msgs = [m for m in messages(join, 6) if m.source is not Source.PARTNER]
    assert offer_all(join, msgs, now=30.0) == [] and join.missing() == [Source.PARTNER]


def test_the_stand_in_is_the_newest_message_received_even_one_ahead():
    """A neighbour that skipped the message of k-1 but sent k's: k's is its latest."""
    join = join_of(MIDDLE)
    offer_all(join, messages(join, 0))
    offer_all(join, [Msg(Source.FORE, 0), Msg(Source.REAR, 0), Msg(Source.PARTNER, 1)], now=1.0)
    assert join.offer(Source.STATE, 1, Msg(Source.STATE, 1), now=1.0) is None
    ready = join.expire(1.0 + DEADLINE)
    assert ready.replaced == (Source.PARTNER,) and ready.inputs.partner == Msg(Source.PARTNER, 1)


def test_expire_without_a_waiting_state_does_nothing_and_a_late_message_in_time_completes():
    join = join_of(END)
    assert join.expire(1e9) is None
    offer_all(join, messages(join, 0))
    assert join.offer(Source.STATE, 1, Msg(Source.STATE, 1), now=0.0) is None
    assert join.offer(Source.FORE, 0, Msg(Source.FORE, 0), now=0.3) is None
    # the deadline counts from when the state began to wait, not from the last message
    ready = join.offer(Source.PARTNER, 0, Msg(Source.PARTNER, 0), now=0.9)
    expect_inputs_of(join, ready, 1)
    assert join.expire(5.0) is None and not join.late
    # a first leg whose operator is silent falls back on the last steering it had
    first = join_of(FIRST)
    offer_all(first, messages(first, 0))
    offer_all(first, [m for m in messages(first, 1) if m.source is not Source.STEERING], now=0.0)
    ready = first.expire(DEADLINE)
    assert ready.replaced == (Source.STEERING,) and ready.inputs.steering == Msg(Source.STEERING, 0)
    assert first.late == {"steering": 1}


def test_the_join_is_the_plain_lookup_of_the_tick_before_for_random_interleavings():
    """Many legs' worth of random interleavings (a neighbour up to one tick ahead): every
    tick is answered once, from exactly the k-1 messages (and steering of k)."""
    rng = random.Random(2024)
    for leg, _trial in itertools.product((FIRST, MIDDLE, END), range(10)):
        join = join_of(leg)
        ahead: list[Msg] = []            # neighbour messages delivered a tick early
        answered = []
        for k in range(40):
            batch = [m for m in messages(join, k) if m not in ahead]
            ahead = [m for m in messages(join, k + 1)[1:]
                     if m.source is not Source.STEERING and rng.random() < 0.5]
            batch += ahead
            rng.shuffle(batch)
            answered += offer_all(join, batch)
        assert [r.tick for r in answered] == list(range(40))
        for r in answered:
            expect_inputs_of(join, r, r.tick)


# ------------------------------------------------------------------ messages on change

def announced_join(leg=MIDDLE) -> TickJoin:
    return TickJoin(CFG, *leg, deadline_s=DEADLINE, announced=True)


def test_on_change_reads_the_announced_stamps_and_waits_for_nothing_else():
    from fcp_gait_ros.core.tickjoin import Announce
    j = announced_join()
    steer = []                                             # a middle leg has no steering
    assert Source.STEERING not in j.needs and not steer
    init = j.offer(Source.STATE, 0, Msg(Source.STATE, 0), announce=Announce())
    assert init is not None and init.inputs.rear == initial_outputs(CFG, 3, Side.LEFT).contact
    # tick 1: the rear Contact was not sent after tick 0 (announced -1): only fore and partner
    assert j.offer(Source.FORE, 0, Msg(Source.FORE, 0)) is None
    assert j.offer(Source.STATE, 1, Msg(Source.STATE, 1), announce=Announce(-1, 0)) is None
    assert j.missing() == [Source.PARTNER]
    r = j.offer(Source.PARTNER, 0, Msg(Source.PARTNER, 0))
    assert r is not None and r.tick == 1 and r.inputs.partner == Msg(Source.PARTNER, 0)
    assert r.inputs.rear == initial_outputs(CFG, 3, Side.LEFT).contact
    # ticks 2, 3: nothing new from the partner (announced 0 again): its tick-0 message stands
    for k in (2, 3):
        j.offer(Source.FORE, k - 1, Msg(Source.FORE, k - 1))
        r = j.offer(Source.STATE, k, Msg(Source.STATE, k), announce=Announce(-1, 0))
        assert r is not None and r.inputs.partner == Msg(Source.PARTNER, 0) and r.inputs.fore == Msg(Source.FORE, k - 1)
    # a rear Contact sent after tick 3, but a state of tick 4 that announces it before it arrives
    j.offer(Source.FORE, 3, Msg(Source.FORE, 3))
    assert j.offer(Source.STATE, 4, Msg(Source.STATE, 4), announce=Announce(3, 0)) is None
    assert j.missing() == [Source.REAR]
    r = j.offer(Source.REAR, 3, Msg(Source.REAR, 3))
    assert r is not None and r.inputs.rear == Msg(Source.REAR, 3)
    # older than the one last read: stale, never used
    assert not j.wants(Source.REAR, 2) and j.wants(Source.REAR, 3) and not j.wants(Source.PARTNER, -1)
    assert j.offer(Source.REAR, 2, Msg(Source.REAR, 2)) is None
    # an announce older than what was read (a command the simulator missed) reads the newer one
    j.offer(Source.FORE, 4, Msg(Source.FORE, 4))
    r = j.offer(Source.STATE, 5, Msg(Source.STATE, 5), announce=Announce(-1, -1))
    assert r is not None and r.inputs.rear == Msg(Source.REAR, 3) and r.inputs.partner == Msg(Source.PARTNER, 0)
    # a duplicate of the announced message is refused, the first one stays
    assert j.offer(Source.REAR, 3, Msg(Source.REAR, 3, copy=1)) is None and j.duplicates == {"rear": 1}


def test_on_change_an_announced_message_that_never_comes_is_replaced_once_then_not_waited_for():
    from fcp_gait_ros.core.tickjoin import Announce
    j = announced_join()
    j.offer(Source.STATE, 0, Msg(Source.STATE, 0), announce=Announce())
    j.offer(Source.FORE, 0, Msg(Source.FORE, 0))
    j.offer(Source.PARTNER, 0, Msg(Source.PARTNER, 0))
    assert j.offer(Source.STATE, 1, Msg(Source.STATE, 1), announce=Announce(0, 0), now=10.0) is None
    assert j.expire(10.5) is None
    r = j.expire(10.0 + DEADLINE)
    assert r is not None and r.replaced == (Source.REAR,) and r.inputs.rear == initial_outputs(CFG, 3, Side.LEFT).contact
    assert j.late == {"rear": 1} and Source.REAR in j.silent
    # the silent rear leg is not waited for again ...
    j.offer(Source.FORE, 1, Msg(Source.FORE, 1))
    r = j.offer(Source.STATE, 2, Msg(Source.STATE, 2), announce=Announce(0, 0), now=12.0)
    assert r is not None and r.replaced == (Source.REAR,) and j.late == {"rear": 2}
    # ... until it speaks again: its message is read at the next tick that announces it
    j.offer(Source.REAR, 2, Msg(Source.REAR, 2))
    assert Source.REAR not in j.silent
    j.offer(Source.FORE, 2, Msg(Source.FORE, 2))
    r = j.offer(Source.STATE, 3, Msg(Source.STATE, 3), announce=Announce(2, 0), now=13.0)
    assert r is not None and r.replaced == () and r.inputs.rear == Msg(Source.REAR, 2)


def test_a_join_with_a_fault_plan_reads_every_tick_messages():
    from fcp_gait_ros.core.faults import FaultPlan
    from fcp_gait_ros.core.scenario import load_scenario
    plan = FaultPlan.from_scenario(CFG, load_scenario("flat"), ["L3"])
    with pytest.raises(ValueError, match="every-tick"):
        TickJoin(CFG, *MIDDLE, plan=plan, announced=True)


def test_outbox_sends_contact_and_in_mode_4_on_change_everything_when_fresh_or_every_tick():
    from dataclasses import replace

    from fcp_gait_ros.core.tickjoin import Outbox, Published
    init = initial_outputs(CFG, *MIDDLE)

    def outputs(k, count=None, stance=None, ready=None):
        c, m = init.contact, init.in_mode_4
        return replace(init, fore_position=replace(init.fore_position, tick=k),
                       contact=replace(c, tick=k, contact_count=c.contact_count if count is None else count),
                       in_mode_4=replace(m, tick=k, in_mode_4=m.in_mode_4 if stance is None else stance,
                                         ready_to_leave=m.ready_to_leave if ready is None else ready))
    o = Outbox(CFG, *MIDDLE)
    assert [w for w, _ in o.after_tick(0, outputs(0))] == ["position"] and o.published == Published(-1, -1)
    assert [w for w, _ in o.after_tick(1, outputs(1, count=init.contact.contact_count + 1))] == ["position",
                                                                                                   "contact"]
    assert o.published == Published(1, -1)
    sent = o.after_tick(2, outputs(2, count=init.contact.contact_count + 1, ready=not init.in_mode_4.ready_to_leave))
    assert [w for w, _ in sent] == ["in_mode_4", "position"] and o.published == Published(1, 2)
    assert sent[0][1].tick == 2
    assert [w for w, _ in o.after_tick(3, outputs(3, count=init.contact.contact_count + 1,
                                                  ready=not init.in_mode_4.ready_to_leave))] == ["position"]
    assert o.sent == {"position": 4, "contact": 1, "in_mode_4": 1}
    # a restarted leg sends everything once; every_tick always
    assert [w for w, _ in o.after_tick(4, outputs(4, count=init.contact.contact_count + 1,
                                                  ready=not init.in_mode_4.ready_to_leave), fresh=True)] == [
        "in_mode_4", "position", "contact"] and o.published == Published(4, 4)
    e = Outbox(CFG, *MIDDLE, every_tick=True)
    for k in range(3):
        assert [w for w, _ in e.after_tick(k, outputs(k))] == ["in_mode_4", "position", "contact"]
        assert e.published == Published(k, k)
    first, end = Outbox(CFG, *FIRST), Outbox(CFG, *END)
    assert [w for w, _ in first.after_tick(0, outputs(0), fresh=True)] == ["in_mode_4", "position"]
    assert [w for w, _ in end.after_tick(0, outputs(0), fresh=True)] == ["in_mode_4", "contact"]
    # position_in_command: the position is never a message of its own, but what the
    # command carries to the rear leg, every tick (not for the end leg: no rear leg)
    c = Outbox(CFG, *MIDDLE, every_tick=True, position_in_command=True)
    out = outputs(5)
    assert [w for w, _ in c.after_tick(5, out)] == ["in_mode_4", "contact"] and c.sent["position"] == 0
    assert c.carried(out) is out.fore_position and o.carried(out) is None
    assert Outbox(CFG, *END, position_in_command=True).carried(out) is None


def test_announce_for_relays_the_rear_contact_and_the_partner_in_mode_4():
    from fcp_gait_ros.core.tickjoin import Announce, Published, announce_for
    pub = {(i, s): Published(10 * i + s.index, 100 * i + s.index) for i in range(1, SEGMENTS + 1) for s in Side}

    def of(i, s):
        return pub[(i, s)]
    assert announce_for(2, Side.LEFT, SEGMENTS, of) == Announce(30, 201)
    assert announce_for(SEGMENTS, Side.RIGHT, SEGMENTS, of) == Announce(-1, 100 * SEGMENTS)   # no rear leg
