"""The launcher's side of faults: the run's UDP-only transport, the scenario's planned
node faults in the processes layout, and respawning nodes that exit (docs/graph.md,
"Failure model").

* :func:`transport_env`: without ``--network`` every participant of the run (the
  launcher's own and every child's) gets a Fast DDS profile whose only transport is
  UDPv4 on 127.0.0.1: no socket of the graph is bound to another interface, so a
  participant on another host -- or in another network namespace of this one -- can
  neither discover the graph nor send into it.  No shared-memory transport: a node
  killed with SIGKILL (a fault, a crash) can leave a shared-memory port's interprocess
  mutex locked, and a neighbour's next publish then blocked in Fast DDS 2.14
  (``SharedMemManager::Port::regenerate_port``, ``interprocess_mutex::lock``) for the
  rest of the run (measured: in 2 of about 100 runs with a killed leg, one to three legs
  stopped answering and ignored SIGINT; eProsima/Fast-DDS#1144 names disabling it as
  the workaround).  UDP on the loopback costs nothing measurable here: processes RTF
  0.45 (0.45-0.54) against 0.43 (0.39-0.48) with shared memory, 3 runs each, 10 s flat.
  The profile is written into the run folder; Fast DDS 2.x reads
  FASTRTPS_DEFAULT_PROFILES_FILE, 3.x FASTDDS_DEFAULT_PROFILES_FILE, so both are set.  With it the run sets
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so that the profile alone decides, as the
  rmw_fastrtps README asks of XML configurations: with LOCALHOST, rmw_fastrtps (Jazzy,
  rmw_fastrtps_shared_cpp/src/participant.cpp) appends its own UDPv4 transport without
  an interface allowlist to the profile's, whose send sockets are bound to 0.0.0.0 and to
  every interface's address.  ``--network`` gets the same profile without the
  interface allowlist (UDPv4 on every interface, still no shared memory: the legs of one
  host are as killable there) and SUBNET, under which rmw_fastrtps keeps the profile's
  transports and adds ROS_STATIC_PEERS as initial peers.  A profile the user set
  already is kept, with LOCALHOST (SUBNET with ``--network``).
* :class:`FaultInjector`: kill -9 (SIGKILL to the process group) or stop (SIGSTOP) a node
  when ``/clock`` has reached one tick past the outage's start -- by then the node has sent
  every message of the tick before, and whatever it sends later is ignored by plan --,
  and SIGCONT a stopped one REJOIN_LEAD_TICKS before its outage ends.  The nodes' own
  plans (the simulator's, the legs') make the rest of the run as in the direct layout.
* :class:`Respawner`: restart a leg node, the operator or the recorder that exits while
  the run goes on (``--no-respawn``: never; ``--max-restarts``: at most so many times
  per node), a killed operator with ``--restore`` (it takes up the latched command), a
  recorder into a new bag (``NAME.1.mcap``, ``NAME.2.mcap``...; the cut one is recovered
  at the end of the run).
"""
from __future__ import annotations

import os
import signal
from pathlib import Path

from fcp_gait_ros.core.faults import FaultPlan, Outage

__all__ = ["udp_profile", "transport_env", "FaultInjector", "Respawner", "PROFILE_VARIABLES"]

#: The Fast DDS participant profile of a run, whose {comment} and {allowlist} are filled
#: by :func:`udp_profile` (see module docstring).
PROFILE_TEMPLATE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- fcp-launch, {comment} (fcp_gait_ros/launch/faults.py) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>fcp_udp</transport_id>
      <type>UDPv4</type>{allowlist}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="fcp_udp_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>fcp_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>{announcement_s}</sec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""
LOOPBACK_ALLOWLIST = """
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>"""


#: A participant of a run announces itself this often [s] (Fast DDS's default: 3 s), so
#: that a launcher's look for another run's nodes (ros/graph_check.py DOMAIN_PROBE_S)
#: sees them within its window: a new participant did not always learn of a running one
#: from its own first announcements (measured on one domain after other participants
#: had exited: 0.2 s in 7 of 10 tries, 1.8 to 2.8 s in 3 -- the running one's next
#: announcement); with 1 s, 0.13 to 0.8 s in 16 of 16.  Cost: none measurable (processes
#: layout, 10 s of ``flat``, 4 A/B pairs: CPU time ratio 1.008 in the median, 0.90-1.02).
ANNOUNCEMENT_PERIOD_S = 1


def udp_profile(network: bool) -> str:
    """The profile's XML: UDPv4 only, on 127.0.0.1 unless ``network`` (every interface)."""
    if network:
        comment, allowlist = "network option: UDPv4 on every interface, no shared memory", ""
    else:
        comment, allowlist = "this host only: UDPv4 on the loopback, no shared memory", LOOPBACK_ALLOWLIST
    return PROFILE_TEMPLATE.format(comment=comment, allowlist=allowlist, announcement_s=ANNOUNCEMENT_PERIOD_S)


#: The profile's file in the run folder, by ``network``.
PROFILE_FILES = {False: "fastdds_loopback.xml", True: "fastdds_network.xml"}
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
#: Set by :func:`transport_env` for every run (see the module docstring).
DISCOVERY_RANGE_VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
#: A stopped node is resumed this many ticks before its outage ends (its backlog of
#: states in the outage is skipped by plan; the neighbours' messages of the tick before
#: its rejoin reach it).  Equal to the simulator's REJOIN_LEAD_TICKS.
CONT_LEAD_TICKS = 5


def transport_env(run_dir: Path, network: bool, environ: dict | None = None) -> dict[str, str]:
    """The variables to set for a run (see module docstring); writes the profile into
    ``run_dir/logs`` unless the user set one.  The discovery range: SUBNET with
    ``network``; without it LOCALHOST beside a profile the user set, else SYSTEM_DEFAULT
    beside the loopback profile."""
    env = os.environ if environ is None else environ
    own = any(env.get(v) for v in PROFILE_VARIABLES)
    scope = "SUBNET" if network else "LOCALHOST" if own else "SYSTEM_DEFAULT"
    if own:
        return {DISCOVERY_RANGE_VARIABLE: scope}
    path = Path(run_dir) / "logs" / PROFILE_FILES[network]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(udp_profile(network))
    return {**{v: str(path.resolve()) for v in PROFILE_VARIABLES}, DISCOVERY_RANGE_VARIABLE: scope}


class FaultInjector:
    """Signals the processes of the plan's node faults at their ticks (module docstring).
    ``children``: the launcher's Children; ``say``: one line of output."""

    def __init__(self, plan: FaultPlan, children, say, control_dt_s: float):
        self.children, self.say, self.dt = children, say, control_dt_s
        self.actions: list[tuple[int, str, Outage]] = []       # (tick, "kill"|"stop"|"cont", outage)
        for o in plan.outages:
            if o.start == 0 and o.for_good:
                continue                                        # never started (--disable-leg)
            sig = "stop" if o.kind == "stop" else "kill"
            self.actions.append((o.start + 1, sig, o))
            if o.kind == "stop":
                self.actions.append((max(o.start + 2, o.end - CONT_LEAD_TICKS), "cont", o))
        self.actions.sort(key=lambda a: a[0])
        self.done: list[tuple[int, str, str, int]] = []          # (tick, action, node, pid)

    @staticmethod
    def child_name(node: str) -> str:
        return node                                             # Children use the node's name

    def on_clock(self, k: int) -> None:
        while self.actions and self.actions[0][0] <= k:
            _, action, o = self.actions.pop(0)
            child = self.children.by_name(o.node)
            if child is None or child.poll() is not None:
                self.say(f"fault {o.origin}: {o.node} is not running; nothing to {action}")
                continue
            sig = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "cont": signal.SIGCONT}[action]
            if action == "kill":
                child.planned = o                               # the Respawner knows it was the plan
            try:
                os.killpg(child.pid, sig)
            except ProcessLookupError:
                continue
            self.done.append((k, action, o.node, child.pid))
            what = {"kill": "killed (SIGKILL)", "stop": "stopped (SIGSTOP)", "cont": "continued (SIGCONT)"}
            self.say(f"fault {o.origin}: {o.node} (pid {child.pid}) {what[action]} at tick {k} "
                     f"(t={k * self.dt:.2f} s)")


class Respawner:
    """Which exited children come back, and how (module docstring)."""

    RESPAWNED_ROLES = ("leg", "operator", "recorder")

    def __init__(self, enabled: bool, max_restarts: int):
        self.enabled, self.max_restarts = enabled, int(max_restarts)
        self.restarts: dict[str, int] = {}

    def decide(self, child) -> tuple[bool, str]:
        """(restart?, why) for a child that exited before the end of the run."""
        planned: Outage | None = getattr(child, "planned", None)
        role = getattr(child, "role", "")
        if planned is not None:
            if planned.for_good:
                return False, f"lost for good by plan ({planned.origin})"
            return True, f"killed by plan ({planned.origin})"
        if role not in self.RESPAWNED_ROLES:
            return False, f"the {role or 'node'} is not respawned"
        if not self.enabled:
            return False, "--no-respawn"
        n = self.restarts.get(child.name, 0)
        if n >= self.max_restarts:
            return False, f"restarted {n} times already (--max-restarts {self.max_restarts})"
        return True, f"restart {n + 1} of at most {self.max_restarts}"

    def count(self, child) -> None:
        if getattr(child, "planned", None) is None:
            self.restarts[child.name] = self.restarts.get(child.name, 0) + 1
