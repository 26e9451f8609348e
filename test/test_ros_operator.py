"""The operator node over real topics: every teleop word and Twist gives the right
steering for the tick of the /clock it answers; bad input is refused, reported on the
status topic and in the log, and the last valid command stays in force.  Also
fcp-teleop against a running operator.
"""
from __future__ import annotations

import json
import math
import sys
import time

import pytest

pytestmark = pytest.mark.ros

from fcp_gait_ros.core.messages import AllocationMode, Command  # noqa: E402
from fcp_gait_ros.core.operator_logic import Operator, TwistInput  # noqa: E402
from fcp_gait_ros.core.steering import speed_to_delta  # noqa: E402


class Harness:
    def __init__(self, context):
        import rclpy
        from geometry_msgs.msg import Twist
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from fcp_gait_msgs.msg import SteeringCommand
        from fcp_gait_ros.ros.common import make_executor
        from fcp_gait_ros.ros.operator_node import OperatorNode
        from fcp_gait_ros.ros.topics import CLOCK, CMD_VEL, OPERATOR_STATUS, STEERING, TELEOP, clock_qos, qos
        self.op = OperatorNode(context=context, status_period_s=0.5)
        self.cfg = self.op.cfg
        self.node = rclpy.create_node("operator_test", context=context, start_parameter_services=False)
        self.pub_word = self.node.create_publisher(String, TELEOP, qos())
        self.pub_twist = self.node.create_publisher(Twist, CMD_VEL, qos())
        self.pub_clock = self.node.create_publisher(Clock, CLOCK, clock_qos())   # as the simulator's
        self.steering, self.status = {}, []
        self.node.create_subscription(SteeringCommand, STEERING, lambda m: self.steering.__setitem__(m.tick, m), qos())
        self.node.create_subscription(String, OPERATOR_STATUS, lambda m: self.status.append(json.loads(m.data)), qos())
        self.ex = make_executor(context)
        self.ex.add_node(self.op.node)
        self.ex.add_node(self.node)
        self.String, self.Twist, self.Clock = String, Twist, Clock
        self.spin_until(lambda: self.pub_word.get_subscription_count() and self.pub_twist.get_subscription_count()
                        and self.pub_clock.get_subscription_count() and self.op.pub_steering.get_subscription_count())

    def spin_until(self, cond, timeout=10.0):
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, "timed out"
            self.ex.spin_once(timeout_sec=0.02)

    def word(self, w):
        n = len(self.status)
        self.pub_word.publish(self.String(data=w))
        self.spin_until(lambda: len(self.status) > n)
        return self.status[-1]

    def twist(self, lx, az):
        n = len(self.status)
        t = self.Twist()
        t.linear.x, t.angular.z = lx, az
        self.pub_twist.publish(t)
        self.spin_until(lambda: len(self.status) > n)
        return self.status[-1]

    def clock(self, k):
        m = self.Clock()
        m.clock.sec, m.clock.nanosec = divmod(k * 10_000_000, 10**9)
        self.pub_clock.publish(m)
        self.spin_until(lambda: k in self.steering)
        return self.steering[k]

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.op.destroy()


@pytest.fixture
def harness(rclpy_context):
    h = Harness(rclpy_context)
    yield h
    h.close()


def test_the_tick_the_simulator_sent_before_the_operator_was_matched_is_answered(rclpy_context):
    """/clock is transient local (topics.clock_qos): a tick published before the
    simulator's writer has matched the operator's reader -- the simulator starts once any
    one reader of /clock, e.g. the launcher's, is matched -- still reaches the operator;
    with a volatile /clock the first legs waited for that tick's steering until their
    deadline.  The writer is another participant's (another context), as the
    simulator's is, and publishes before the operator exists."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    from fcp_gait_ros.ros.topics import CLOCK, clock_qos
    other = rclpy.Context()
    rclpy.init(context=other)
    h = None
    try:
        sim = rclpy.create_node("early_clock", context=other, start_parameter_services=False)
        pub = sim.create_publisher(Clock, CLOCK, clock_qos())
        m = Clock()
        m.clock.sec, m.clock.nanosec = 0, 70_000_000            # tick 7
        pub.publish(m)
        h = Harness(rclpy_context)                              # the operator, created after it
        h.spin_until(lambda: h.op.tick == 7, timeout=10.0)
        sim.destroy_node()
    finally:
        if h is not None:
            h.close()
        rclpy.shutdown(context=other)


def _reference(cfg, item, tick, sequence):
    """The steering a fresh operator gives for ``item`` (a Command or a TwistInput)."""
    twin = Operator(cfg)
    twin.apply(item)
    ref = twin.steering(tick)
    ref.sequence = sequence
    return ref


def _check(h, msg, command, tick, sequence, item=None):
    ref = _reference(h.cfg, command if item is None else item, tick, sequence)
    assert msg.tick == tick
    assert msg.command == int(command) == int(ref.command)
    assert msg.allocation == int(ref.allocation)
    assert msg.propulsion_distance_left == ref.propulsion_distance_left
    assert msg.propulsion_distance_right == ref.propulsion_distance_right
    assert msg.turn_rate == ref.turn_rate
    assert msg.sequence == sequence
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == tick * 10_000_000


def test_every_word_maps_to_its_steering(harness):
    """Heading tracking (shipped): a word is its default speed (as the symmetric Delta_1)
    and turn rate r*; the first legs make the asymmetry (the open loop of VI.B:
    test_core_steering.py::test_paper_operator_keeps_the_open_loop_deltas)."""
    h = harness
    st_cfg = h.cfg.gait.steering
    walk = speed_to_delta(h.cfg.operator.default_speed_mps, st_cfg.speed_table_mps, st_cfg.speed_table_delta_m)
    rate = st_cfg.turn_rate_rad_per_s
    assert h.cfg.operator.initial_command == "forward"
    _check(h, h.clock(0), Command.FORWARD, 0, 0)
    expect = [("left", Command.LEFT, AllocationMode.LEFT, walk, rate),
              ("right", Command.RIGHT, AllocationMode.RIGHT, walk, -rate),
              ("stop", Command.STOP, AllocationMode.FORWARD, 0.0, 0.0),
              ("forward", Command.FORWARD, AllocationMode.FORWARD, walk, 0.0),
              ("  LEFT ", Command.LEFT, AllocationMode.LEFT, walk, rate)]
    for seq, (word, command, alloc, delta, turn) in enumerate(expect, start=1):
        st = h.word(word)
        assert st["command"] == word.strip().lower() and st["sequence"] == seq
        assert st["since_tick"] == seq          # the tick after the last /clock seen
        msg = h.clock(seq)
        _check(h, msg, command, seq, seq)
        if st_cfg.turn_allocation:
            assert msg.allocation == int(alloc)
        assert (msg.propulsion_distance_left, msg.propulsion_distance_right, msg.turn_rate) == (delta, delta, turn)


def test_twists_follow_teleop_twist_keyboard(harness):
    """Proportional: linear.x through the speed table, angular.z as r* (clamped)."""
    h = harness
    dead = h.cfg.operator.twist_deadband
    st_cfg = h.cfg.gait.steering
    cases = [((0.0, 0.5), Command.LEFT), ((0.3, -0.5), Command.RIGHT), ((0.2, 0.0), Command.FORWARD),
             ((0.0, 0.0), Command.STOP), ((0.2, dead / 2), Command.FORWARD), ((-0.2, 0.0), Command.STOP),
             ((0.15, 0.1), Command.LEFT)]
    tick = 0
    for (lx, az), command in cases:
        h.twist(lx, az)
        tick += 1
        msg = h.clock(tick)
        assert msg.command == int(command), (lx, az)
        _check(h, msg, command, tick, h.op.operator.sequence, TwistInput(lx, az))
    assert msg.turn_rate == 0.1
    assert msg.propulsion_distance_left == speed_to_delta(0.15, st_cfg.speed_table_mps, st_cfg.speed_table_delta_m)


def test_bad_input_is_refused_reported_and_the_last_command_kept(harness, capfd):
    h = harness
    h.word("left")
    _check(h, h.clock(1), Command.LEFT, 1, 1)
    st = h.word("jump")
    assert st["command"] == "left" and st["rejected"] == 1 and "jump" in st["last_error"]
    st = h.twist(math.nan, 0.0)
    assert st["command"] == "left" and st["rejected"] == 2 and "non-finite" in st["last_error"]
    st = h.twist(0.1, math.inf)
    assert st["rejected"] == 3
    st = h.twist(50.0, 0.0)                      # absurd
    assert st["rejected"] == 4 and "beyond" in st["last_error"]
    for _ in range(20):                          # a flood: warnings are rate-limited
        h.word("fly")
    _check(h, h.clock(2), Command.LEFT, 2, 1)    # still the last valid command
    assert h.status[-1]["rejected"] == 24
    err = capfd.readouterr().err
    assert "refused" in err and "keeping 'left'" in err
    assert err.count("refused") <= 3, err        # one line per second at most


def test_status_published_periodically(harness):
    h = harness
    n = len(h.status)
    h.spin_until(lambda: len(h.status) >= n + 2, timeout=3.0)
    assert h.status[-1]["command"] == "forward"


def test_fcp_teleop_sends_one_word(procs, rclpy_context):
    from fcp_gait_ros.ros.common import make_executor
    from fcp_gait_ros.ros.operator_node import OperatorNode
    op = OperatorNode(context=rclpy_context)
    ex = make_executor(rclpy_context)
    ex.add_node(op.node)
    try:
        p = procs.start_module("fcp_gait_ros.ros.teleop", "right", timeout=60)
        end = time.monotonic() + 60
        while p.running and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert p.wait(5) == 0, p.output()
        assert op.operator.command is Command.RIGHT
        assert "operator: right" in p.output()
    finally:
        ex.shutdown()
        op.destroy()


def test_fcp_teleop_unknown_word_lists_the_words(procs):
    p = procs.start_module("fcp_gait_ros.ros.teleop", "jump", timeout=30)
    assert p.wait(30) == 2
    out = p.output()
    assert "unknown command 'jump'" in out and "forward, left, right, stop" in out
    assert "Traceback" not in out


def test_fcp_teleop_interactive_without_a_tty_reads_lines(procs, rclpy_context):
    """stdin not a terminal: one word per line; q quits."""
    import subprocess

    from fcp_gait_ros.ros.common import make_executor
    from fcp_gait_ros.ros.operator_node import OperatorNode
    op = OperatorNode(context=rclpy_context)
    ex = make_executor(rclpy_context)
    ex.add_node(op.node)
    env = dict(procs.env)
    proc = subprocess.Popen([sys.executable, "-u", "-m", "fcp_gait_ros.ros.teleop"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        end = time.monotonic() + 20
        while op.sub_teleop.get_publisher_count() < 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        proc.stdin.write(b"left\nbogus\n")
        proc.stdin.flush()
        end = time.monotonic() + 20
        while op.operator.command is not Command.LEFT and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert op.operator.command is Command.LEFT
        proc.stdin.write(b"q\n")
        proc.stdin.flush()
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, out
        assert b"unknown word 'bogus'" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        ex.shutdown()
        op.destroy()


def test_scheduled_word_takes_effect_exactly_at_its_tick(harness):
    """word@TICK (the launcher's schedule): held until /clock(TICK), whenever it arrives."""
    h = harness
    _check(h, h.clock(0), Command.FORWARD, 0, 0)
    st = h.word("left@3")
    assert st["pending"] == [[3, "left"]] and st["command"] == "forward"
    h.word("right@5")
    _check(h, h.clock(1), Command.FORWARD, 1, 0)
    _check(h, h.clock(2), Command.FORWARD, 2, 0)
    _check(h, h.clock(3), Command.LEFT, 3, 1)
    _check(h, h.clock(4), Command.LEFT, 4, 1)
    _check(h, h.clock(5), Command.RIGHT, 5, 2)
    assert h.status[-1]["since_tick"] == 5 and h.status[-1]["pending"] == []
    # too late for its tick: from the next one, counted
    st = h.word("stop@5")
    assert st["late"] == 1 and st["pending"] == [[6, "stop"]]
    _check(h, h.clock(6), Command.STOP, 6, 3)
    # malformed
    for bad in ("left@", "left@x", "left@-3", "jump@9"):
        st = h.word(bad)
        assert st["command"] == "stop" and st["pending"] == []
    assert h.status[-1]["rejected"] == 4
    # a scenario's timed Twist: exact floats, exactly at its tick
    st = h.word("twist:0.15,0.1@8")
    assert st["pending"] == [[8, "twist:0.15,0.1"]]
    _check(h, h.clock(7), Command.STOP, 7, 3)
    _check(h, h.clock(8), Command.LEFT, 8, 4, TwistInput(0.15, 0.1))
