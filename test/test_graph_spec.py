"""The decentralised graph (ros/topics.py graph_spec) and fcp-graph-check's verdict on an
observed graph (ros/graph_check.py check_graph), without ROS: each leg reads exactly its
own state and its neighbours' topics -- its fore leg's position out of the fore leg's
command (``sim.fore_position: in_command``) or its position topic (``topic``) -- and a
subscription to anything else is named."""
from __future__ import annotations

from fcp_gait_ros.ros.graph_check import check_graph
from fcp_gait_ros.ros.topics import graph_spec

N = 4


def _observed(spec) -> dict:
    """The graph a run with that spec shows (the infrastructure topics every node has)."""
    return {fqn: {"subscriptions": sorted(s.subscriptions),
                  "publications": sorted([*s.publications, "/rosout", "/parameter_events"])}
            for fqn, s in spec.items()}


def test_a_leg_reads_its_fore_legs_position_out_of_its_command_or_its_own_topic():
    carried, topic = graph_spec(N), graph_spec(N, position_in_command=False)
    l3, r1, l4 = carried["/fcp/leg_L3"], carried["/fcp/leg_R1"], carried["/fcp/leg_L4"]
    assert set(l3.subscriptions) == {"/fcp/leg_L3/state", "/fcp/leg_R3/in_mode_4", "/fcp/leg_L2/command",
                                     "/fcp/leg_L4/contact"}
    assert l3.publications == {"/fcp/leg_L3/command": 2, "/fcp/leg_L3/in_mode_4": 1, "/fcp/leg_L3/contact": 1}
    assert r1.publications["/fcp/leg_R1/command"] == 2 and "/fcp/steering" in r1.subscriptions
    assert l4.publications["/fcp/leg_L4/command"] == 1          # the end leg: the simulator only
    assert not [t for s in carried.values() for t in [*s.subscriptions, *s.publications] if t.endswith("/position")]
    assert "/fcp/leg_L2/position" in topic["/fcp/leg_L3"].subscriptions
    assert topic["/fcp/leg_L3"].publications["/fcp/leg_L3/position"] == 1
    assert topic["/fcp/leg_L3"].publications["/fcp/leg_L3/command"] == 1
    # the simulator reads every command in both
    assert carried["/fcp/simulator"].subscriptions == topic["/fcp/simulator"].subscriptions


def test_check_graph_passes_the_spec_and_names_what_is_not_a_neighbour():
    for carried in (True, False):
        spec = graph_spec(N, carried)
        assert check_graph(_observed(spec), N, carried) == []
        # the other setting's graph is not this one's
        assert check_graph(_observed(spec), N, not carried) != []
    g = _observed(graph_spec(N))
    g["/fcp/leg_L3"]["subscriptions"].append("/fcp/leg_R1/command")     # a leg that is not its neighbour
    assert check_graph(g, N) == ["/fcp/leg_L3: subscribes to /fcp/leg_R1/command, which is not one of its "
                                 "neighbours' topics"]
