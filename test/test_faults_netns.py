"""Across hosts for real: two network namespaces joined by a veth pair, made and removed
by the test (docs/graph.md, "Multi-host use").

* ``--network``: the simulator and the operator in one namespace, the twenty legs in the
  other; DDS discovers across the link and the trajectory equals the direct layout's;
* the link cut for 2 s in the middle of a run: the graph recovers (or stops with a named
  error) and never hangs -- what it does is in the summary;
* the default's promise: without ``--network`` a ROS 2 participant in the other namespace
  neither discovers the graph nor gets a word or a forged LegCommand into it; with
  ``--network`` the same participant does (so the probe can fail).

Needs root (CAP_NET_ADMIN) to make namespaces; the test is skipped where that is not
permitted.  The two namespaces share /dev/shm, so the data crosses the link only without
the shared-memory transport: the graphs run with the launcher's own UDP-only profiles
(``--network``: RUN_DIR/logs/fastdds_network.xml), the outsider probe with the same
``--network`` profile (launch.faults.udp_profile).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosproc import LOCKSTEP_ARGS

from fcp_gait_ros.launch.faults import udp_profile

pytestmark = pytest.mark.ros

SCENARIO = """\
name: netns
duration_s: 30.0
terrain: {type: flat}
commands:
  - {t: 0.0, command: forward}
"""
PROBE = r'''
"""A participant in the other namespace: looks for the graph, sends it 'left' and forged commands."""
import json, sys, time
import rclpy
from std_msgs.msg import String
from fcp_gait_msgs.msg import LegCommand
rclpy.init()
node = rclpy.create_node("outsider")
teleop = node.create_publisher(String, "/fcp/teleop", 10)
cmd = node.create_publisher(LegCommand, "/fcp/leg_L3/command", 10)
seen = set()
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
    seen |= {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces() if ns.startswith("/fcp")}
    teleop.publish(String(data="left"))
    c = LegCommand()
    c.segment, c.side = 4, 0
    c.desired_joint_angles = [float("nan")] * 3
    cmd.publish(c)
print(json.dumps({"seen": sorted(seen), "teleop_matched": teleop.get_subscription_count()}), flush=True)
'''


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


@pytest.fixture
def netns(tmp_path):
    """Two namespaces A (10.231.7.1) and B (10.231.7.2) joined by a veth pair."""
    tag = f"{os.getpid() % 100000}"
    a, b, va, vb = f"fcpA{tag}", f"fcpB{tag}", f"fva{tag}", f"fvb{tag}"
    probe = _ip("netns", "add", a)
    if probe.returncode != 0:
        pytest.skip(f"cannot make network namespaces here ({probe.stderr.strip()}); needs CAP_NET_ADMIN")
    try:
        steps = [("netns", "add", b), ("link", "add", va, "type", "veth", "peer", "name", vb),
                 ("link", "set", va, "netns", a), ("link", "set", vb, "netns", b),
                 ("-n", a, "addr", "add", "10.231.7.1/24", "dev", va), ("-n", b, "addr", "add", "10.231.7.2/24", "dev", vb),
                 ("-n", a, "link", "set", "lo", "up"), ("-n", b, "link", "set", "lo", "up"),
                 ("-n", a, "link", "set", va, "up"), ("-n", b, "link", "set", vb, "up"),
                 ("-n", a, "route", "add", "224.0.0.0/4", "dev", va), ("-n", b, "route", "add", "224.0.0.0/4", "dev", vb)]
        for step in steps:
            r = _ip(*step)
            assert r.returncode == 0, f"ip {' '.join(step)}: {r.stderr}"
        profile = tmp_path / "udp_only.xml"
        profile.write_text(udp_profile(network=True))
        yield {"a": a, "b": b, "va": va, "vb": vb, "profile": profile}
    finally:
        _ip("netns", "del", a)
        _ip("netns", "del", b)


def _shm_segments(pid: int) -> list[str]:
    """The Fast DDS shared-memory segments (/dev/shm/fastrtps_*) process ``pid`` maps:
    none when its participants have no shared-memory transport."""
    return sorted({ln.split()[-1] for ln in Path(f"/proc/{pid}/maps").read_text().splitlines()
                   if "/dev/shm/fastrtps_" in ln})


def _in(ns: str, *argv) -> list[str]:
    return ["ip", "netns", "exec", ns, *map(str, argv)]


def _launch(procs, ns, run_dir, scen, *extra, name):
    argv = _in(ns, sys.executable, "-u", "-m", "fcp_gait_ros.launch.cli", "--scenario", scen,
               "--run-dir", run_dir, *LOCKSTEP_ARGS, *extra)
    return procs.start(argv, name=name, timeout=300)


def _direct_sha(procs, tmp_path, scen, duration) -> str:
    run_dir = tmp_path / "direct"
    p = procs.start_module("fcp_gait_ros.launch.cli", "--layout", "direct", "--scenario", scen, "--duration",
                           duration, "--run-dir", run_dir, "--quiet", name="direct", timeout=200)
    assert p.wait(200) == 0, p.output()
    return json.loads((run_dir / "summary.json").read_text())["trajectory_sha256"]


def _two_hosts(procs, netns, tmp_path, scen, duration, domain, *extra):
    common = ["--network", "--domain-id", domain, "--duration", duration, *extra]
    host_a = _launch(procs, netns["a"], tmp_path / "a", scen, *common, "--only", "sim,operator", name="host-a")
    host_b = _launch(procs, netns["b"], tmp_path / "b", scen, *common, "--only", "legs", name="host-b")
    return host_a, host_b


def test_sim_and_operator_on_one_host_legs_on_the_other_give_the_direct_trajectory(procs, netns, tmp_path):
    scen = tmp_path / "netns.yaml"
    scen.write_text(SCENARIO)
    host_a, host_b = _two_hosts(procs, netns, tmp_path, scen, 2.0, 171)
    assert host_a.wait(300) == 0, host_a.output() + host_b.output()
    assert host_b.wait(60) == 0, host_b.output()
    assert "all 22 nodes up and matched" in host_a.output()
    assert all((tmp_path / h / "logs" / "fastdds_network.xml").is_file() for h in ("a", "b"))
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["deadline_misses"] == 0 and summary["ticks"] == 200
    assert summary["trajectory_sha256"] == _direct_sha(procs, tmp_path, scen, 2.0)


def test_a_link_cut_for_2_s_is_survived_and_reported_never_a_hang(procs, netns, tmp_path):
    scen = tmp_path / "netns.yaml"
    scen.write_text(SCENARIO)
    host_a, host_b = _two_hosts(procs, netns, tmp_path, scen, 12.0, 172, "--realtime",
                                "--param", "sim.command_deadline_s:=0.5", "--param", "sim.neighbour_deadline_s:=0.5")
    host_a.wait_for_output("starting the simulation", timeout=200)
    time.sleep(3.0)
    assert _ip("-n", netns["a"], "link", "set", netns["va"], "down").returncode == 0
    time.sleep(2.0)
    assert _ip("-n", netns["a"], "link", "set", netns["va"], "up").returncode == 0
    rc = host_a.wait(240)                         # the run ends by itself: no hang
    out = host_a.output()
    assert rc in (0, 1), out
    if rc == 1:                                   # stopped: with one line that names what failed
        assert "error:" in out
        return
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["ticks"] == 1200 and not summary.get("interrupted")
    cut = [f for f in summary["faults"] if not f["planned"]]
    assert summary["deadline_misses"] >= 1 and cut, summary   # the cut is in the summary ...
    assert all(f["tick_rejoined"] is not None for f in cut), cut   # ... and every leg came back
    host_b.wait(60)


@pytest.mark.parametrize("network", [False, True], ids=["default", "with_network"])
def test_without_network_a_participant_next_door_can_neither_see_nor_command_the_graph(
        procs, netns, tmp_path, network):
    scen = tmp_path / "netns.yaml"
    scen.write_text(SCENARIO)
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    domain = 173 if network else 174
    extra = ["--network"] if network else []
    graph = _launch(procs, netns["a"], tmp_path / "a", scen, "--domain-id", domain, "--duration", 6.0,
                    "--realtime", *extra, name="graph")
    graph.wait_for_output("starting the simulation", timeout=200)
    assert _shm_segments(graph.pid) == []                 # the launcher's participant: UDP only
    outsider = procs.start(_in(netns["b"], sys.executable, "-u", probe, 4.0), name="outsider", timeout=60,
                           env={"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                "ROS_STATIC_PEERS": "10.231.7.1", "FASTRTPS_DEFAULT_PROFILES_FILE": str(netns["profile"]),
                                "FASTDDS_DEFAULT_PROFILES_FILE": str(netns["profile"])})
    assert outsider.wait(60) == 0, outsider.output()
    seen = json.loads(outsider.output().strip().splitlines()[-1])
    assert graph.wait(200) == 0, graph.output()
    out = graph.output()
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    if network:                                   # the probe works: it sees the graph and gets in
        assert "/fcp/operator" in seen["seen"] and seen["teleop_matched"] >= 1, seen
        assert "live teleop input seen" in out or summary["rejected_messages"].get("/fcp/simulator")
        return
    assert seen == {"seen": [], "teleop_matched": 0}, seen
    assert "live teleop input seen" not in out
    assert "/fcp/simulator" not in summary["rejected_messages"]          # no forged command arrived
    assert summary["trajectory_sha256"] == _direct_sha(procs, tmp_path, scen, 6.0)


def test_a_default_run_binds_its_dds_sockets_to_the_loopback_only(procs, tmp_path):
    """What `ss -lnup` shows during a default single-process run (issue: 0.0.0.0:29410):
    every UDP socket of the run on 127.0.0.1, or on the discovery multicast group (joined
    on the loopback only); and no shared-memory segment mapped.  The tests run with
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, under which rmw_fastrtps adds a UDPv4
    transport of its own whose send sockets are bound to 0.0.0.0 and to every interface:
    the launcher sets SYSTEM_DEFAULT for the run."""
    scen = tmp_path / "netns.yaml"
    scen.write_text(SCENARIO)
    p = procs.start_module("fcp_gait_ros.launch.cli", "--layout", "single-process", "--scenario", scen,
                           "--duration", 4.0, "--realtime", "--domain-id", 175, "--run-dir", tmp_path / "run",
                           name="single", timeout=120)
    p.wait_for_output("starting the simulation", timeout=100)
    assert _shm_segments(p.pid) == []                     # every node of the run: UDP only
    base = 7400 + 250 * 175
    rows = [ln for ln in subprocess.run(["ss", "-lnup"], capture_output=True, text=True).stdout.splitlines()
            if f"pid={p.pid}," in ln]
    assert p.wait(100) == 0, p.output()
    bound = [ln.split()[3] for ln in rows]
    # RTPS well-known ports of the domain: multicast base + 0, participant 0's unicast
    # base + 10 (metatraffic) / base + 11 (user)
    assert {f"127.0.0.1:{base + 10}", f"127.0.0.1:{base + 11}"} <= set(bound), rows
    assert all(a.startswith(("127.0.0.1:", "239.255.0.1:")) for a in bound), rows
    assert Path(tmp_path / "run" / "logs" / "fastdds_loopback.xml").is_file()
