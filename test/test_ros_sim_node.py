"""The lockstep simulator node: with one leg's commands withheld it waits
sim.command_deadline_s once, then holds that leg's last command without waiting for it
again (a silent leg, counted in the summary's faults; warned once) and carries on to the
end of the run; /clock and the states go out once per tick with the tick's stamp."""
from __future__ import annotations

import json
import time

import pytest

pytestmark = pytest.mark.ros

TICKS = 5


def test_withheld_leg_counts_deadline_misses_and_carries_on(rclpy_context, tmp_path, capfd):
    from rosgraph_msgs.msg import Clock

    from fcp_gait_msgs.msg import LegState
    from fcp_gait_ros.core.frames import Side
    from fcp_gait_ros.core.lockstep import leg_ids
    from fcp_gait_ros.core.options import resolve_scenario
    from fcp_gait_ros.ros.common import make_executor
    from fcp_gait_ros.ros.leg_node import LegNode
    from fcp_gait_ros.ros.operator_node import OperatorNode
    from fcp_gait_ros.ros.sim_node import SimNode
    from fcp_gait_ros.ros.topics import CLOCK, leg_topic, qos

    args = ["--ros-args", "-p", "sim.command_deadline_s:=0.3", "-p", "sim.neighbour_deadline_s:=0.05"]
    sim = SimNode(resolve_scenario("flat"), duration_s=TICKS * 0.01, run_dir=tmp_path, layout="test",
                  context=rclpy_context, cli_args=args)
    owned = [sim, OperatorNode(context=rclpy_context, cli_args=args)]
    owned += [LegNode(f"{s.value}{i}", context=rclpy_context, cli_args=args)
              for i, s in leg_ids(10) if (i, s) != (2, Side.LEFT)]       # leg_L2 is missing
    probe = owned[1].node
    clocks, states = [], []
    probe.create_subscription(Clock, CLOCK, lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos())
    probe.create_subscription(LegState, leg_topic(5, Side.RIGHT, "state"), lambda m: states.append(m.tick), qos())
    ex = make_executor(rclpy_context)
    for o in owned:
        ex.add_node(o.node)
    try:
        end = time.monotonic() + 20
        while sim.ready.missing() != ["pub /fcp/leg_L2/state 0/1", "sub /fcp/leg_L2/command 0/1"] \
                or not owned[1].ready.ready:
            assert time.monotonic() < end, sim.ready.missing()
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.2)
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)
        assert sim.state == "waiting"              # not every command topic is matched: no autostart
        t0 = time.monotonic()
        sim.start()
        while not sim.done:
            assert time.monotonic() - t0 < 20
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
        assert sim.state == "finished"
        assert sim.deadline_misses == 1
        assert wall >= 0.3 * 0.95                    # it did wait for the deadline once
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["deadline_misses"] == 1 and summary["ticks"] == TICKS
        assert summary["deadline_misses_per_leg"] == {"leg_L2": 1}
        assert summary["faults"] == [{"node": "leg_L2", "fault": "no command", "origin": "unplanned",
                                      "planned": False, "tick_failed": 0, "t_failed_s": 0.0,
                                      "tick_rejoined": None, "t_rejoined_s": None, "missed_ticks": TICKS,
                                      "commands_held": TICKS}]
        assert summary["layout"] == "test"
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert clocks == [k * 10_000_000 for k in range(TICKS)]
        assert states == list(range(TICKS))
        err = capfd.readouterr().err
        assert err.count("no command from leg_L2") == 1, err
    finally:
        ex.shutdown()
        for o in owned:
            o.destroy()
