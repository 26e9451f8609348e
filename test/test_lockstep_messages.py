"""Messages on change (``sim.lockstep_messages``, core/tickjoin.py): publishing Contact and
In-Mode-4 only when they change, read at the stamps the simulator announces, and the fore
position in the LegCommand (``sim.fore_position: in_command``) give the trajectory of
publishing every message every tick, bit for bit, with fewer messages; a run with a fault
plan publishes Contact and In-Mode-4 every tick.

The direct layout runs the same joins and outboxes as the leg nodes (core/lockstep.py);
the ROS layouts are compared with it in test_launch_graph.py and test_ros_leg_node.py.
"""
from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from fcp_gait_ros.core.config import load_config  # noqa: E402
from fcp_gait_ros.core.faults import FaultPlan  # noqa: E402
from fcp_gait_ros.core.lockstep import on_change  # noqa: E402
from fcp_gait_ros.core.scenario import load_scenario  # noqa: E402
from fcp_gait_ros.sim.run import run_scenario  # noqa: E402

TICKS = 300         # 3 s: a turn, landings and lift-offs of every leg


def _run(mode: str, scenario: str = "turn", fore_position: str = "topic") -> dict:
    cfg = load_config(overrides={"sim.lockstep_messages": mode, "sim.fore_position": fore_position})
    return run_scenario(cfg, load_scenario(scenario), ticks=TICKS, keep_history=False).summary


@pytest.mark.parametrize("scenario", ["turn", "stairs"])
def test_on_change_gives_the_every_tick_trajectory_with_fewer_messages(scenario):
    every, change = _run("every_tick", scenario), _run("on_change", scenario)
    carried = _run("on_change", scenario, "in_command")
    assert change["trajectory_sha256"] == every["trajectory_sha256"] == carried["trajectory_sha256"]
    e, c = every["lockstep_messages"], change["lockstep_messages"]
    assert e["per_tick"] == e["every_tick_protocol"] == 98 and e["ratio"] == 1.0    # N = 10: 10N - 2
    kinds = c["by_kind_per_tick"]
    assert kinds["state"] == kinds["command"] == 20 and kinds["position"] == 18     # positions every tick
    # Contact and In-Mode-4 change at landings and mode changes only: a few per tick, not 38
    assert 0 < kinds["contact"] + kinds["in_mode_4"] < 5
    assert c["per_tick"] < 0.7 * e["per_tick"]
    # the positions ride in the commands: the 2N commands, states, /clock, steering and the few others
    k = carried["lockstep_messages"]["by_kind_per_tick"]
    assert k["position"] == 0 and k["command"] == 20
    assert carried["lockstep_messages"]["per_tick"] == pytest.approx(c["per_tick"] - 18, abs=1e-6)
    assert carried["lockstep_messages"]["ratio"] <= 0.5


def test_a_fault_plan_publishes_every_message_every_tick():
    cfg = load_config()
    assert on_change(cfg) and not on_change(cfg, FaultPlan.from_scenario(cfg, load_scenario("flat"), ["L5"]))
    assert not on_change(load_config(overrides={"sim.lockstep_messages": "every_tick"}))
    from fcp_gait_ros.core.lockstep import DirectLoop
    plan = FaultPlan.from_scenario(cfg, load_scenario("flat"), ["L5"])
    r = run_scenario(cfg, load_scenario("flat"), ticks=50, keep_history=False, plan=plan)
    assert isinstance(r.loop, DirectLoop) and not r.loop.on_change
    kinds = r.summary["lockstep_messages"]["by_kind_per_tick"]
    # every leg but L5 (lost from the start) sends its messages every tick, the position in its command
    assert kinds["in_mode_4"] == 19 and kinds["position"] == 0 and kinds["contact"] == 17
    topic = load_config(overrides={"sim.fore_position": "topic"})
    r = run_scenario(topic, load_scenario("flat"), ticks=50, keep_history=False, plan=plan)
    kinds = r.summary["lockstep_messages"]["by_kind_per_tick"]
    assert kinds["in_mode_4"] == 19 and kinds["position"] == 17 and kinds["contact"] == 17
