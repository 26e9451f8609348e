"""``fcp-graph-check``: inspect a running graph and assert that it is decentralised.

Lists every node with its subscriptions and publications (from DDS discovery, as
``ros2 node info`` would) and checks, against :func:`fcp_gait_ros.ros.topics.graph_spec`:

* exactly 2N leg nodes ``/fcp/leg_<side><segment>`` exist, no more, no fewer;
* each leg node subscribes to exactly its own state, its fore leg's position
  (segment > 1), its rear leg's contact (segment < N), its partner's in_mode_4 and, for
  the first legs, /fcp/steering -- and to nothing else but the launcher's notices of
  exited nodes (/fcp/faults);
* each leg node publishes exactly its command, in_mode_4, position (segment < N) and
  contact (segment > 1), besides the infrastructure topics every node has (/rosout,
  /parameter_events), /fcp/ready and its counts of refused messages (/fcp/rejections);
* the simulator and the operator are present.

Prints one line per problem naming the node, then PASS or FAIL; exit 0 on PASS, 1 on
FAIL, 2 on bad usage.  N comes from the parameters (``--params``/``--param``, like
fcp-launch) or ``--segments``.

    fcp-graph-check [--segments N] [--timeout S] [--quiet] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from fcp_gait_ros.core.config import ConfigError, load_config
from fcp_gait_ros.core.lockstep import position_in_command
from fcp_gait_ros.core.options import OptionError, parse_param_overrides
from fcp_gait_ros.ros.common import StopFlag, fail, init_context, split_ros_args
from fcp_gait_ros.ros.topics import FAULTS, NAMESPACE, READY, REJECTIONS, graph_spec

__all__ = ["main", "check_graph", "snapshot", "run_nodes_on_domain", "DOMAIN_PROBE_S"]

PROG = "fcp-graph-check"
INFRA_PUBLICATIONS = {"/rosout", "/parameter_events", READY, REJECTIONS}
INFRA_SUBSCRIPTIONS = {FAULTS}         # the launcher's notice of a node that exited, not a neighbour


def snapshot(node) -> dict[str, dict[str, list[str]]]:
    """fqn -> {"subscriptions": [...], "publications": [...]} of every node seen."""
    out = {}
    for name, ns in node.get_node_names_and_namespaces():
        fqn = f"{ns.rstrip('/')}/{name}"
        try:
            subs = sorted(t for t, _ in node.get_subscriber_names_and_types_by_node(name, ns))
            pubs = sorted(t for t, _ in node.get_publisher_names_and_types_by_node(name, ns))
        except Exception:  # the node left between the two calls
            continue
        out[fqn] = {"subscriptions": subs, "publications": pubs}
    return out


#: How long a launcher looks for another run's nodes before it starts its own [s, wall]
#: (run_nodes_on_domain).  A new participant on this host saw a running graph's first node
#: 0.01 to 0.32 s after it was created (5 tries, with and without the run's UDP profile,
#: idle cores); with 2 cores shared by a test session, 1 s once missed a node that had
#: been up for seconds.  The processes layout looks while its fork server imports.
DOMAIN_PROBE_S = 2.0


def run_nodes_on_domain(context, window_s: float = DOMAIN_PROBE_S, poll_s: float = 0.02) -> list[str]:
    """The nodes of another FCP run on this context's ROS domain: the fully qualified
    names in ``/fcp`` that DDS discovery shows within ``window_s`` (sorted; empty if none).

    Two runs on one domain read each other's messages: a leg takes the other run's
    neighbour message of a tick as its own and refuses its own as the duplicate.  The
    launcher calls this before it starts any node of its own (launch/cli.py) and refuses
    to start.  Returns as soon as one is seen; a graph with no such node costs the whole
    window.  The probe is a node ``/fcp/domain_probe_<pid>`` (two launchers that start at
    once see each other's) and is destroyed before returning."""
    # rclpy when called, as in main: the launcher imports this module before any ROS is up
    import rclpy
    probe = f"domain_probe_{os.getpid()}"
    node = rclpy.create_node(probe, namespace=NAMESPACE, context=context, start_parameter_services=False)
    try:
        end = time.monotonic() + window_s
        while True:
            seen = sorted(f"{NAMESPACE}/{name}" for name, ns in node.get_node_names_and_namespaces()
                          if ns == NAMESPACE and name != probe)
            if seen or time.monotonic() >= end:
                return seen
            time.sleep(poll_s)
    finally:
        node.destroy_node()


def check_graph(graph: dict[str, dict[str, list[str]]], segments: int,
                position_in_command: bool = True) -> list[str]:
    """Problems of an observed graph (empty: decentralised as designed; topics.graph_spec)."""
    spec = graph_spec(segments, position_in_command)
    problems = []
    legs_seen = sorted(f for f in graph if f.startswith(f"{NAMESPACE}/leg_"))
    legs_expected = sorted(f for f, s in spec.items() if s.role == "leg")
    if len(legs_seen) != len(legs_expected):
        problems.append(f"{len(legs_seen)} leg nodes, expected exactly {len(legs_expected)} (2N, N={segments})")
    for f in sorted(set(legs_expected) - set(legs_seen)):
        problems.append(f"{f}: missing")
    for f in sorted(set(legs_seen) - set(legs_expected)):
        problems.append(f"{f}: not a leg of a {segments}-segment robot")
    for f in legs_expected:
        if f not in graph:
            continue
        want_subs = set(spec[f].subscriptions)
        got_subs = set(graph[f]["subscriptions"]) - INFRA_SUBSCRIPTIONS
        for t in sorted(got_subs - want_subs):
            problems.append(f"{f}: subscribes to {t}, which is not one of its neighbours' topics")
        for t in sorted(want_subs - got_subs):
            problems.append(f"{f}: does not subscribe to {t}")
        want_pubs = set(spec[f].publications)
        got_pubs = set(graph[f]["publications"]) - INFRA_PUBLICATIONS
        for t in sorted(got_pubs - want_pubs):
            problems.append(f"{f}: publishes {t}, which is not one of its own topics")
        for t in sorted(want_pubs - got_pubs):
            problems.append(f"{f}: does not publish {t}")
    for f, s in spec.items():
        if s.role != "leg" and f not in graph:
            problems.append(f"{f}: missing ({s.role})")
    return problems


def _format(graph, spec_names) -> list[str]:
    lines = []
    for f in sorted(graph):
        g = graph[f]
        lines.append(f"{f}")
        lines.append(f"  subscribes: {', '.join(g['subscriptions']) or '-'}")
        pubs = [t for t in g["publications"] if t not in INFRA_PUBLICATIONS]
        lines.append(f"  publishes:  {', '.join(pubs) or '-'}")
    return lines


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=PROG, description="Check that a running FCP graph is decentralised.")
    parser.add_argument("--segments", type=int, default=None, help="N (default: robot.segments of the parameters)")
    parser.add_argument("--params", action="append", default=[], metavar="FILE", help="parameter overlay")
    parser.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE", help="parameter override")
    parser.add_argument("--timeout", type=float, default=10.0,
                        help="seconds to wait for the graph to be complete and stable (default 10)")
    parser.add_argument("--quiet", action="store_true", help="only problems and PASS/FAIL")
    parser.add_argument("--json", action="store_true", help="print the observed graph as JSON")
    args = parser.parse_args(own)
    try:
        cfg = load_config(None, parse_param_overrides(args.param), args.params)
    except (ConfigError, OptionError) as exc:
        return fail(PROG, str(exc))
    segments = cfg.robot.segments if args.segments is None else args.segments
    carried = position_in_command(cfg)
    if segments < 1:
        return fail(PROG, "--segments must be >= 1")
    stop = StopFlag().install()
    context = init_context([PROG] + ros_args)
    import rclpy  # after the arguments are checked: a usage error needs no ROS
    node = rclpy.create_node("fcp_graph_check", context=context, start_parameter_services=False)
    try:
        # discovery is gradual: wait until the graph is complete and has not changed for 1 s
        end = time.monotonic() + args.timeout
        graph, stable_since, problems = {}, time.monotonic(), ["no graph yet"]
        while time.monotonic() < end and not stop.stopped:
            g = snapshot(node)
            if g != graph:
                graph, stable_since = g, time.monotonic()
                problems = check_graph(graph, segments, carried)
            elif not problems and time.monotonic() - stable_since > 1.0:
                break
            time.sleep(0.1)
        graph.pop(node.get_fully_qualified_name(), None)
        problems = check_graph(graph, segments, carried)
        if args.json:
            print(json.dumps(graph, indent=2))
        elif not args.quiet:
            print(f"{len(graph)} nodes:")
            for line in _format(graph, None):
                print("  " + line)
        for p in problems:
            print(f"FAIL: {p}")
        n_legs = sum(1 for f in graph if f.startswith(f"{NAMESPACE}/leg_"))
        if problems:
            print(f"FAIL: {len(problems)} problem(s)")
            return 1
        print(f"PASS: {n_legs} leg nodes, each subscribed to its own state and its neighbours' topics only")
        return 0
    finally:
        node.destroy_node()
        if context.ok():
            context.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
