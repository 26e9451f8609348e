"""The lockstep simulator node ``/fcp/simulator``: the simulator is the clock.

Each control tick k it publishes ``/clock`` (k * control_dt) and then the 2N LegStates
of tick k, waits until every leg's LegCommand of tick k has arrived, and advances the
:class:`fcp_gait_ros.sim.run.SimulationRun` by one tick (ten physics steps).  A command
still missing ``sim.command_deadline_s`` of wall time after the states went out is
replaced by that leg's last command, counted as a deadline miss (logged once per leg);
the leg is then *silent*: later ticks do not wait for it and hold its last command
(counted in the summary's ``faults``) until a command of it for the current tick comes
in again.  The run goes on.

Faults (docs/graph.md, "Failure model").  Every command is checked before it is used
(core/validate.py: its leg id, finite targets within the joint limits, a stamp that
matches the current tick; a second one of a tick is a duplicate); a refused one is
counted in the summary's ``rejected_messages`` and never used.  The scenario's fault plan
(core/faults.py) says which legs are out at which ticks: for those the simulator waits
for nothing and applies :func:`~fcp_gait_ros.core.faults.held_command` (stance hold, or
lifted clear of the ground when lost for good); commands that a dying leg still sends
for them are ignored.  Before a planned rejoin of a restarted node (a leg or the
operator) the lockstep waits, REJOIN_LEAD_TICKS ticks ahead, until that node has
announced itself on /fcp/ready with a new PID (so the rejoin tick does not depend on
how fast the process came back), for at most REJOIN_TIMEOUT_S.

The loop runs in the subscription callbacks: the last command of tick k steps the
world and publishes tick k+1 (no polling timer).  A one-shot wall-clock timer catches
the deadline; with ``--realtime`` another one holds a tick back until its wall time
(never faster than real time).  Trunk poses (``/fcp/trunk_poses``, frame odom) and
markers (``/fcp/markers``) go out every ``sim.pose_publish_period_ticks`` /
``sim.marker_publish_period_ticks`` ticks; the robot as ROS tools know it -- the URDF on
``/robot_description`` and ``/tf_static`` (latched), ``/tf``, ``/joint_states`` and the head's
IMU ``/fcp/head/imu`` every few ticks -- by :class:`fcp_gait_ros.ros.robot_state.RobotStatePublisher`.

The first tick waits for a message on ``/fcp/simulator/start`` (the launcher sends it
once every node is up and the scenario's t=0 command is in force) or, with
``--autostart``, for this node's own endpoints to be matched.  At the end of the run
(the scenario's duration or ``--duration``) it writes ``summary.json`` and
``history.npz`` into ``--run-dir``, publishes ``finished`` on ``/fcp/simulator/status``
and exits 0.  Stopped early (SIGINT), it writes the partial summary with
``"interrupted": true``.

    fcp-sim --scenario flat [--duration S] [--run-dir DIR] [--realtime] [--progress]
            [--layout NAME] [--seed N] [--gui] [--autostart] [--snapshot-times T,T,...]
            [--animation FPS] [--ros-args ...]
"""
from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from pathlib import Path

from geometry_msgs.msg import Point, Pose, PoseArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Empty, String
from visualization_msgs.msg import Marker, MarkerArray

from fcp_gait_msgs.msg import LegCommand, LegState
from fcp_gait_ros.core import validate
from fcp_gait_ros.core.config import ConfigError
from fcp_gait_ros.core.faults import FaultLog, FaultPlan, held_command
from fcp_gait_ros.core.frames import leg_name
from fcp_gait_ros.core.lockstep import leg_ids, leg_index, lockstep_messages, position_in_command
from fcp_gait_ros.core.options import OptionError, parse_times, resolve_scenario, ticks_for
from fcp_gait_ros.core.scenario import ScenarioError
from fcp_gait_ros.core.tickjoin import Published, announce_for
from fcp_gait_ros.ros import cdr
from fcp_gait_ros.ros.common import (
    ReadyReporter,
    StopFlag,
    die_with_parent,
    exit_process,
    fail,
    init_context,
    make_executor,
    shutdown,
    spin_until,
    split_ros_args,
)
from fcp_gait_ros.ros.params import ParameterError, declare_config
from fcp_gait_ros.ros.robot_state import RobotStatePublisher
from fcp_gait_ros.ros.topics import (
    CLOCK,
    FAULTS,
    MARKERS,
    NAMESPACE,
    ODOM_FRAME,
    READY,
    SIM_NODE,
    SIM_START,
    SIM_STATUS,
    TRUNK_POSES,
    clock_qos,
    leg_topic,
    qos,
    ready_qos,
)
from fcp_gait_ros.sim.progress import Progress
from fcp_gait_ros.sim.run import SimulationRun, write_run_outputs
from fcp_gait_ros.sim.ticktimes import TickTimes

__all__ = ["SimNode", "main", "add_sim_arguments", "REJOIN_LEAD_TICKS", "REJOIN_TIMEOUT_S"]

PROG = "fcp-sim"
#: A restarted node must be up (announced on /fcp/ready) this many ticks before it rejoins:
#: its neighbours' messages of the ticks before reach it.
REJOIN_LEAD_TICKS = 5
#: The longest the lockstep waits for a restarted node before it goes on without it [s].
REJOIN_TIMEOUT_S = 30.0
_DECODE_ERRORS = (ValueError, IndexError, UnicodeDecodeError, struct.error)


class SimNode:
    def __init__(self, scenario, *, duration_s: float | None = None, run_dir: Path | None = None,
                 summary_path: Path | None = None, layout: str = "processes",
                 realtime: bool = False, progress: bool = False, autostart: bool = False,
                 gui: bool = False, context=None, cli_args: list[str] | None = None,
                 tick_times: Path | None = None, snapshot_times: list | None = None,
                 animation_fps: float | None = None):
        self.node = node = Node(SIM_NODE, namespace=NAMESPACE, context=context, cli_args=cli_args,
                                start_parameter_services=False)
        try:
            self.cfg, _ = declare_config(node)
        except Exception:
            node.destroy_node()
            raise
        cfg = self.cfg
        self.log = node.get_logger()
        self.scenario = scenario
        self.layout, self.realtime = layout, realtime
        self.run_dir, self.summary_path = run_dir, summary_path
        self.dt = cfg.sim.control_dt_s
        self.total_ticks = ticks_for(duration_s if duration_s is not None else scenario.duration_s, self.dt)
        self.stamps = cdr.StampMaker(self.dt)
        self.run = SimulationRun(cfg, scenario, gui=gui, snapshot_times_s=snapshot_times,
                                 run_ticks=self.total_ticks, animation_fps=animation_fps)
        self.legs = leg_ids(cfg.robot.segments)
        self.n_legs = len(self.legs)
        self.plan = FaultPlan.from_scenario(cfg, scenario)
        self.faults = FaultLog(self.plan, self.dt)
        self._outages = [self.plan.outages_of(leg_name(seg, side)) for seg, side in self.legs]
        self._planned = any(self._outages)
        self._out_now: list = [None] * self.n_legs       # the outage covering the current tick
        self._silent = [False] * self.n_legs              # missed a deadline, not heard from since
        self._n_silent = 0
        self._pending_back: dict[int, tuple[str, str]] = {}   # leg back after an outage: its first command
        self._computed: list = [None] * self.n_legs       # the last command each leg computed
        self._expected = self.n_legs                      # commands awaited this tick
        self.rejections = validate.Rejections(self.log.warning)
        self.ignored_from_out = 0                         # commands of a leg that is out (a dying process)
        self.ready_pids: dict[str, int] = {}              # node -> PID of its latest /fcp/ready
        self._pid_at_outage: dict[tuple[str, str], int | None] = {}
        self._rejoin_timer = None
        self._rejoin_waiting_since: float | None = None
        self._rejoin_gate_done: set[tuple[str, str]] = set()
        self.rejoin_wait_s = 0.0
        self._wall_out: dict[tuple[str, str], list] = {}  # (node, origin) -> [wall at start, wall back]
        lost0 = [bool(o) and any(x.start == 0 and x.for_good for x in o) for o in self._outages]
        self.progress = Progress(self.total_ticks * self.dt) if progress else None
        self._x0 = float(self.run.sim.trunk_poses()[0, 0])
        q = qos()
        self.state = "waiting"
        self.autostart = autostart
        self._start_requested = False
        self.tick = 0                               # tick whose commands are awaited
        self._slots: list = [None] * self.n_legs
        self._received = 0
        # messages on change (core/tickjoin.py): each leg's latest Published stamps, from its
        # commands, relayed in its neighbours' next states; and the neighbour messages counted
        self._published: list[Published] = [Published()] * self.n_legs
        self._published_now: list[Published | None] = [None] * self.n_legs
        self._sent = {"position": 0, "contact": 0, "in_mode_4": 0}
        self._position_in_command = position_in_command(self.cfg)   # no position messages of their own
        # benchmark instrumentation (fcp-bench): state published / command received per leg
        self.tick_times = None
        if tick_times is not None:
            self.tick_times = TickTimes(self.total_ticks, self.n_legs, tick_times, layout)

        # /clock, the states and the commands travel as serialized bytes (ros/cdr.py)
        self.pub_clock = node.create_publisher(Clock, CLOCK, clock_qos())   # transient local: clock_qos
        self.pub_states, self._frames = [], []
        for seg, side in self.legs:
            self.pub_states.append(node.create_publisher(LegState, leg_topic(seg, side, "state"), q))
            self._frames.append(leg_name(seg, side).encode())
        self.pub_poses = node.create_publisher(PoseArray, TRUNK_POSES, q)
        self.pub_markers = node.create_publisher(MarkerArray, MARKERS, q)
        self.pub_status = node.create_publisher(String, SIM_STATUS, q)
        # /robot_description and /tf_static go out now (latched), /tf, /joint_states and
        # the head's IMU every few ticks (ros/robot_state.py)
        self.robot_state = RobotStatePublisher(node, self.run.sim, cfg, self.stamps.dt_ns)
        self._m_status = String()
        self.sub_commands = [
            node.create_subscription(LegCommand, leg_topic(seg, side, "command"), self._command_cb(j), q,
                                     raw=True)
            for j, (seg, side) in enumerate(self.legs)]
        self.sub_start = node.create_subscription(Empty, SIM_START, self._on_start, q)
        self.sub_faults = node.create_subscription(String, FAULTS, self._on_fault_notice, q)
        self.sub_ready = node.create_subscription(String, READY, self._on_ready_msg,
                                                  ready_qos(depth=max(100, 8 * self.n_legs)))
        self.ready = ReadyReporter(node, [(self.pub_clock, 1)] + [(p, 0 if lost else 1)
                                                                  for p, lost in zip(self.pub_states, lost0)],
                                   [(s, 0 if lost else 1) for s, lost in zip(self.sub_commands, lost0)],
                                   on_ready=self._on_ready)

        self._last_commands = list(self.run.sim.standing_commands(0))
        self.deadline_misses = 0
        self.misses_per_leg = [0] * self.n_legs
        self.stale_commands = 0
        self.wall_start: float | None = None
        self.wall_time_s = 0.0
        self.summary: dict | None = None
        self._deadline_timer = node.create_timer(cfg.sim.command_deadline_s, self._on_deadline)
        self._deadline_timer.cancel()
        self._pace_timer = None
        self._status_timer = node.create_timer(1.0, self.publish_status)
        self._poses_msg = self._markers_msg = None
        # where the wall time goes: from publishing the states to the last command
        # (legs + transport) and from there to publishing the next states (physics + states)
        self._t_published = time.perf_counter()
        self._t_end = None
        self._legs_time_s = self._sim_time_s = 0.0

    @property
    def done(self) -> bool:
        return self.state in ("finished", "interrupted")

    # ------------------------------------------------------------------ start
    def _on_ready(self) -> None:
        self.log.info("all endpoints matched")
        if self.state == "waiting":
            self.state = "ready"
        self.publish_status()
        if self.autostart or self._start_requested:
            self.start()

    def _on_start(self, msg) -> None:
        self._start_requested = True
        if self.ready.ready:
            self.start()
        else:
            self.log.info("start requested; waiting for every endpoint to match: "
                          + ", ".join(self.ready.missing()))

    def start(self) -> None:
        if self.state not in ("waiting", "ready"):
            return
        self.state = "running"
        self.log.info(f"running {self.total_ticks} ticks ({self.total_ticks * self.dt:.2f} s sim) of "
                      f"scenario '{self.scenario.name}'{' in real time' if self.realtime else ''}")
        self.publish_status()
        self.wall_start = time.perf_counter()
        if self.tick_times is not None:
            self.tick_times.loop_start_ns = time.perf_counter_ns()
        self._gate_then_begin()

    # ------------------------------------------------------------------ faults
    def _on_ready_msg(self, msg) -> None:
        try:
            info = json.loads(msg.data)
            self.ready_pids[str(info["node"])] = int(info.get("pid", 0))
        except (ValueError, KeyError, TypeError):
            self.rejections.refuse("ready announcement", "not JSON with node and pid", time.monotonic())

    def _on_fault_notice(self, msg) -> None:
        """The launcher's notice of a leg that exited (unplanned): it is silent from now on."""
        try:
            info = json.loads(msg.data)
            name, event = str(info["node"]).rsplit("/", 1)[-1], str(info["event"])
        except (ValueError, KeyError, TypeError):
            self.rejections.refuse("fault notice", "not JSON with node and event", time.monotonic())
            return
        names = [leg_name(seg, side) for seg, side in self.legs]
        if event != "exited" or name not in names:
            return
        j = names.index(name)
        if self._silent[j] or self._out_now[j] is not None:
            return
        self._silent[j] = True
        self._n_silent += 1
        self.faults.unplanned_out(name, self.tick, "exited")
        self.log.warning(f"tick {self.tick}: {name} exited (the launcher says); holding its last command and "
                         "not waiting for it until it answers again")
        if self.state == "running" and self._slots[j] is None:
            self._expected -= 1
            if self._expected <= self._received:
                self._end_tick()

    def _node_outages(self):
        """(node, outage) of every planned outage of a restarted node (legs, operator)."""
        for o in self.plan.outages:
            if o.kind == "kill" and o.end is not None and o.node != "recorder":
                yield o

    def _rejoin_blockers(self, k: int) -> list[str]:
        """Restarted nodes that must rejoin within REJOIN_LEAD_TICKS of tick k and have not
        announced themselves yet."""
        out = []
        for o in self._node_outages():
            key = (o.node, o.origin)
            if key in self._rejoin_gate_done or key not in self._pid_at_outage \
                    or not (max(o.end - REJOIN_LEAD_TICKS, o.start + 1) <= k < o.end):
                continue
            if self.ready_pids.get(f"{NAMESPACE}/{o.node}") != self._pid_at_outage[key]:
                self._rejoin_gate_done.add(key)
                continue
            out.append(o.node)
        return out

    def _mark_outage_starts(self, k: int) -> None:
        for o in self._node_outages():
            if o.start == k:
                self._pid_at_outage[(o.node, o.origin)] = self.ready_pids.get(f"{NAMESPACE}/{o.node}")

    def _gate_then_begin(self) -> None:
        """Publish the next tick, unless a restarted node that rejoins soon is not up yet:
        then poll every 20 ms (REJOIN_TIMEOUT_S at most)."""
        k = self.run.tick
        if self._planned or self.plan.outages:
            self._mark_outage_starts(k)
            blockers = self._rejoin_blockers(k)
            if blockers:
                now = time.perf_counter()
                if self._rejoin_waiting_since is None:
                    self._rejoin_waiting_since = now
                    self.log.info(f"tick {k}: waiting for {', '.join(blockers)} to come back (restarted; "
                                  f"it rejoins at a planned tick)")
                if now - self._rejoin_waiting_since > REJOIN_TIMEOUT_S:
                    self.log.error(f"tick {k}: {', '.join(blockers)} did not come back within "
                                   f"{REJOIN_TIMEOUT_S:.0f} s; going on without waiting for it")
                    for o in self._node_outages():
                        self._rejoin_gate_done.add((o.node, o.origin))
                else:
                    if self._rejoin_timer is None:
                        self._rejoin_timer = self.node.create_timer(0.02, self._on_rejoin_poll)
                    return
            if self._rejoin_waiting_since is not None:
                self.rejoin_wait_s += time.perf_counter() - self._rejoin_waiting_since
                self._rejoin_waiting_since = None
            if self._rejoin_timer is not None:
                self._rejoin_timer.cancel()
                self.node.destroy_timer(self._rejoin_timer)
                self._rejoin_timer = None
        self._begin_tick()

    def _on_rejoin_poll(self) -> None:
        if self.state == "running":
            self._gate_then_begin()

    def _update_outages(self, k: int) -> None:
        """Which legs are out at tick k (plan), and how many commands the tick waits for."""
        now = time.perf_counter()
        for j, outs in enumerate(self._outages):
            cur = None
            for o in outs:
                if o.covers(k):
                    cur = o
                    break
            prev = self._out_now[j]
            if cur is not prev:
                if prev is not None:
                    self._wall_out.setdefault((prev.node, prev.origin), [now, None])
                    self._pending_back[j] = (prev.node, prev.origin)
                if cur is not None:
                    self._wall_out[(cur.node, cur.origin)] = [now, None]
            self._out_now[j] = cur
        self._expected = sum(1 for o, quiet in zip(self._out_now, self._silent) if o is None and not quiet)
        # a leg out and silent at once is not double-counted: out wins

    # ------------------------------------------------------------------ the tick
    def _begin_tick(self) -> None:
        k = self.run.tick
        self.tick = k
        if self._planned:
            self._update_outages(k)
        else:
            self._expected = self.n_legs - self._n_silent
        stamp_ns = k * self.stamps.dt_ns
        self.pub_clock.publish(cdr.encode_clock(stamp_ns))
        states = self.run.leg_states()
        encode = cdr.encode_leg_state
        tt = self.tick_times
        published, n = self._published, self.cfg.robot.segments

        def of(segment, side) -> Published:
            return published[leg_index(segment, side)]
        announces = [announce_for(seg, side, n, of) for seg, side in self.legs]
        if tt is None:
            for pub, frame, s, a in zip(self.pub_states, self._frames, states, announces):
                pub.publish(encode(s, stamp_ns, frame, a))
        else:
            row, now_ns = tt.published[k], tt.now
            for j, (pub, frame, s, a) in enumerate(zip(self.pub_states, self._frames, states, announces)):
                data = encode(s, stamp_ns, frame, a)
                row[j] = now_ns()
                pub.publish(data)
        self._deadline_timer.reset()
        sim = self.cfg.sim
        if k % sim.pose_publish_period_ticks == 0:
            self._publish_poses(k)
        if k % sim.marker_publish_period_ticks == 0:
            self._publish_markers(k)
        self.robot_state.on_tick(k)
        now = time.perf_counter()
        if self._t_end is not None:
            self._sim_time_s += now - self._t_end
        self._t_published = now

    def _command_cb(self, j: int):
        slots = self._slots
        tt = self.tick_times
        seg, side = self.legs[j]
        lower, upper = self.cfg.robot.joint_lower_rad, self.cfg.robot.joint_upper_rad
        dt_ns = self.stamps.dt_ns
        refuse = self.rejections.refuse

        def cb(data: bytes):
            if self.state != "running":
                self.stale_commands += 1
                return
            try:
                tick = cdr.tick_of(data)
                c, published = cdr.decode_command_published(data)
            except _DECODE_ERRORS:
                refuse("command", "undecodable", time.monotonic(), leg_name(seg, side))
                return
            if tick != self.tick:
                self.stale_commands += 1
                refuse("command", "stamp from the past" if tick < self.tick else "stamp from the future",
                       time.monotonic(), f"{leg_name(seg, side)}, tick {tick} at tick {self.tick}")
                return
            if self._out_now[j] is not None:
                self.ignored_from_out += 1       # a leg that is out (its dying process)
                return
            bad = validate.check_leg_command(c, seg, side, lower, upper) or \
                validate.check_stamp(tick, cdr.stamp_ns(data), dt_ns)
            if bad is not None:
                refuse("command", bad, time.monotonic(), f"on {leg_name(seg, side)}'s topic, tick {tick}")
                return
            if slots[j] is not None:
                refuse("command", "duplicate", time.monotonic(), f"{leg_name(seg, side)}, tick {tick}")
                return
            if tt is not None:
                tt.received[self.tick, j] = tt.now()
            slots[j] = c
            self._published_now[j] = published
            self._received += 1
            if self._silent[j]:                  # heard from again: waited for from now on
                self._silent[j] = False
                self._n_silent -= 1
                self._expected += 1
                self.faults.unplanned_back(leg_name(seg, side), tick)
            pending = self._pending_back
            if pending and j in pending:
                key = pending.pop(j)
                if key in self._wall_out:
                    self._wall_out[key][1] = time.perf_counter()
            if self._received == self._expected:
                self._end_tick()
        return cb

    def _on_deadline(self) -> None:
        self._deadline_timer.cancel()
        if self.state != "running" or (self._expected and self._received >= self._expected):
            return                               # the tick ended already (a late timer callback)
        for j, m in enumerate(self._slots):
            if m is None and self._out_now[j] is None and not self._silent[j]:
                self.deadline_misses += 1
                self.misses_per_leg[j] += 1
                seg, side = self.legs[j]
                self._silent[j] = True
                self._n_silent += 1
                self.faults.unplanned_out(leg_name(seg, side), self.tick, "no command")
                if self.misses_per_leg[j] == 1:
                    self.log.warning(f"tick {self.tick}: no command from {leg_name(seg, side)} within "
                                     f"{self.cfg.sim.command_deadline_s} s; holding its last command and "
                                     "not waiting for it until it answers again (warned once per leg; "
                                     "counted as deadline misses and in the summary's faults)")
        self._end_tick()

    def _end_tick(self) -> None:
        self._deadline_timer.cancel()
        self._t_end = now = time.perf_counter()
        self._legs_time_s += now - self._t_published
        slots, last = self._slots, self._last_commands
        commands = []
        k = self.tick
        published, now, sent, n = self._published, self._published_now, self._sent, self.cfg.robot.segments
        carried = self._position_in_command
        for j in range(self.n_legs):
            c = slots[j]
            if c is not None:
                last[j] = self._computed[j] = c
                slots[j] = None
                p, old = now[j], published[j]
                now[j] = None
                # never older than before (a late command the deadline already replaced)
                published[j] = Published(max(p.contact_tick, old.contact_tick), max(p.in_mode_4_tick, old.in_mode_4_tick))
                seg = self.legs[j][0]
                sent["position"] += seg < n and not carried  # the neighbour messages of tick k it sent
                sent["contact"] += seg > 1 and p.contact_tick == k
                sent["in_mode_4"] += p.in_mode_4_tick == k
            elif self._out_now[j] is not None:
                o = self._out_now[j]
                seg, side = self.legs[j]
                c = last[j] = held_command(self.cfg, seg, side, k, self._computed[j], o.for_good)
                self.faults.held(o.node, o)
            else:
                c = last[j]
                if self._silent[j]:
                    self.faults.unplanned_held(leg_name(*self.legs[j]))
            commands.append(c)
        self._received = 0
        self.run.advance(commands)
        done = self.run.tick
        if self.progress is not None and done % 10 == 0:
            self.progress.update(done * self.dt, float(self.run.sim.trunk_poses()[0, 0]) - self._x0)
        if done >= self.total_ticks:
            self.finish()
            return
        if self.realtime:
            delay = self.wall_start + done * self.dt - time.perf_counter()
            if delay > 0.0005:
                self._pace_timer = self.node.create_timer(delay, self._on_pace)
                return
        self._gate_then_begin()

    def _on_pace(self) -> None:
        if self._pace_timer is not None:
            self._pace_timer.cancel()
            self.node.destroy_timer(self._pace_timer)
            self._pace_timer = None
        if self.state == "running":
            self._gate_then_begin()

    # ------------------------------------------------------------------ end
    def finish(self, interrupted: bool = False) -> None:
        if self.summary is not None:
            return
        self._deadline_timer.cancel()
        self.wall_time_s = time.perf_counter() - self.wall_start if self.wall_start else 0.0
        if self.tick_times is not None:
            self.tick_times.loop_end_ns = time.perf_counter_ns()
            self.tick_times.write(self.run.tick)
        summary = self.run.summary(self.layout, self.wall_time_s, self.deadline_misses)
        summary["ticks"] = self.run.tick
        summary["lockstep_messages"] = lockstep_messages(self.cfg.robot.segments, self.run.tick, self._sent)
        if self.run.tick:
            summary["wall_ms_per_tick"] = {
                "legs": round(1e3 * self._legs_time_s / self.run.tick, 3),
                "simulator": round(1e3 * self._sim_time_s / max(1, self.run.tick - 1), 3)}
        if interrupted:
            summary["interrupted"] = True
        if self.deadline_misses:
            summary["deadline_misses_per_leg"] = {
                leg_name(seg, side): n for (seg, side), n in zip(self.legs, self.misses_per_leg) if n}
        summary["faults"] = self.faults.summary(self.run.tick)
        for f in summary["faults"]:
            marks = self._wall_out.get((f.get("node"), f.get("origin")))
            if marks is not None and marks[1] is not None:
                f["wall_out_s"] = round(marks[1] - marks[0], 3)   # state of the first tick out -> command back
        if self.rejoin_wait_s:
            summary["rejoin_wait_s"] = round(self.rejoin_wait_s, 3)
        if self.ignored_from_out:
            summary["commands_from_legs_out"] = self.ignored_from_out
        summary["rejected_messages"] = {"/fcp/simulator": dict(self.rejections.counts)} if self.rejections.counts else {}
        self.summary = summary
        write_run_outputs(self.run, summary, self.run_dir, self.summary_path)
        if self.progress is not None:
            self.progress.update(self.run.tick * self.dt,
                                 float(self.run.sim.trunk_poses()[0, 0]) - self._x0, force=True)
        self.state = "interrupted" if interrupted else "finished"
        self.log.info(f"{self.state} after {self.run.tick} ticks, {self.wall_time_s:.2f} s wall "
                      f"(RTF {summary['rtf']}), forward {summary['forward_m']} m, "
                      f"deadline misses {self.deadline_misses}, trajectory {summary['trajectory_sha256'][:16]}")
        self.publish_status()

    def status(self) -> dict:
        return {"state": self.state, "tick": self.run.tick, "ticks": self.total_ticks,
                "ready": self.ready.ready, "deadline_misses": self.deadline_misses,
                "run_dir": str(self.run_dir) if self.run_dir else None,
                "trajectory_sha256": self.summary["trajectory_sha256"] if self.summary else None}

    def publish_status(self) -> None:
        if self.state == "waiting" and not self.ready.ready:
            missing = self.ready.missing()
            status = dict(self.status(), missing=missing[:8])
        else:
            status = self.status()
        self._m_status.data = json.dumps(status)
        self.pub_status.publish(self._m_status)

    # ------------------------------------------------------------------ visualisation
    def _publish_poses(self, k: int) -> None:
        msg = self._poses_msg
        if msg is None:
            msg = self._poses_msg = PoseArray()
            msg.header.frame_id = ODOM_FRAME
            msg.poses = [Pose() for _ in range(self.cfg.robot.segments)]
        self.stamps.set(msg.header.stamp, k)
        for pose, row in zip(msg.poses, self.run.sim.trunk_poses()):
            p, q = pose.position, pose.orientation
            p.x, p.y, p.z = float(row[0]), float(row[1]), float(row[2])
            q.x, q.y, q.z, q.w = float(row[3]), float(row[4]), float(row[5]), float(row[6])
        self.pub_poses.publish(msg)

    def _publish_markers(self, k: int) -> None:
        sim, robot = self.run.sim, self.cfg.robot
        n = robot.segments
        if self._markers_msg is None:
            arr = MarkerArray()
            for i in range(n):
                m = Marker(ns="trunks", id=i, type=Marker.CUBE, action=Marker.ADD)
                m.header.frame_id = ODOM_FRAME
                m.scale.x, m.scale.y, m.scale.z = robot.trunk.depth_m, robot.trunk.width_m, robot.trunk.height_m
                m.color.r, m.color.g, m.color.b, m.color.a = 0.55, 0.35, 0.2, 1.0
                arr.markers.append(m)
            legs = Marker(ns="legs", id=0, type=Marker.LINE_LIST, action=Marker.ADD)
            legs.header.frame_id = ODOM_FRAME
            legs.scale.x = 0.02
            legs.color.r, legs.color.g, legs.color.b, legs.color.a = 0.8, 0.8, 0.8, 1.0
            legs.pose.orientation.w = 1.0
            legs.points = [Point() for _ in range(2 * self.n_legs)]
            contacts = Marker(ns="contacts", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
            contacts.header.frame_id = ODOM_FRAME
            contacts.scale.x = contacts.scale.y = contacts.scale.z = 2.5 * robot.tip.radius_m
            contacts.color.r, contacts.color.g, contacts.color.b, contacts.color.a = 0.1, 0.8, 0.2, 1.0
            contacts.pose.orientation.w = 1.0
            arr.markers += [legs, contacts]
            self._markers_msg = arr
        arr = self._markers_msg
        poses = sim.trunk_poses()
        frames = sim.leg_frames(poses)
        tips = sim.tip_world_positions()
        forces = sim.sensed_tip_forces()
        for m in arr.markers:
            self.stamps.set(m.header.stamp, k)
        for i in range(n):
            pose = arr.markers[i].pose
            row = poses[i]
            pose.position.x, pose.position.y, pose.position.z = float(row[0]), float(row[1]), float(row[2])
            o = pose.orientation
            o.x, o.y, o.z, o.w = float(row[3]), float(row[4]), float(row[5]), float(row[6])
        legs, contacts = arr.markers[n], arr.markers[n + 1]
        for j in range(self.n_legs):
            a, b = legs.points[2 * j], legs.points[2 * j + 1]
            origin = frames[j][0]
            a.x, a.y, a.z = float(origin[0]), float(origin[1]), float(origin[2])
            b.x, b.y, b.z = float(tips[j][0]), float(tips[j][1]), float(tips[j][2])
        threshold = self.cfg.sim.contact_force_threshold_n
        contacts.points = [Point(x=float(t[0]), y=float(t[1]), z=float(t[2]))
                           for t, f in zip(tips, forces) if f > threshold]
        self.pub_markers.publish(arr)

    def destroy(self) -> None:
        try:
            self.node.destroy_node()
        finally:
            self.run.close()


def add_sim_arguments(parser) -> None:
    parser.add_argument("--scenario", default="flat", help="scenario name or file (default: flat)")
    parser.add_argument("--duration", type=float, default=None, help="sim seconds (default: the scenario's)")
    parser.add_argument("--run-dir", type=Path, default=None, help="folder for summary.json and history.npz")
    parser.add_argument("--summary", type=Path, default=None, help="also write the summary JSON here")
    parser.add_argument("--layout", default="processes", help="layout name written into the summary")
    parser.add_argument("--realtime", action="store_true", help="never run faster than the wall clock")
    parser.add_argument("--progress", action="store_true", help="progress line on stderr")
    parser.add_argument("--autostart", action="store_true",
                        help="start when every endpoint is matched (no launcher)")
    parser.add_argument("--seed", type=int, default=None, help="heightfield seed")
    parser.add_argument("--gui", action="store_true", help="PyBullet GUI (needs a display)")
    parser.add_argument("--tick-times", type=Path, default=None, metavar="FILE.npz",
                        help="write when each state went out and its command came back (fcp-bench)")
    parser.add_argument("--snapshot-times", type=parse_times, default=None, metavar="T,T,...",
                        help="render the world at these sim times [s] into RUN_DIR/snapshots.npz")
    parser.add_argument("--animation", type=float, default=None, metavar="FPS",
                        help="render frames of a moving picture at FPS per sim second into "
                             "RUN_DIR/animation.npz (fcp-report RUN_DIR --animation encodes it)")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=PROG, description="The lockstep simulator node of the FCP graph.")
    add_sim_arguments(parser)
    args = parser.parse_args(own)
    try:
        scenario = resolve_scenario(args.scenario, args.seed)
    except ScenarioError as exc:
        return fail(PROG, str(exc))
    die_with_parent()
    stop = StopFlag().install()
    context = init_context(["fcp-sim"] + ros_args)
    sim = executor = None
    try:
        try:
            sim = SimNode(scenario, duration_s=args.duration, run_dir=args.run_dir, summary_path=args.summary,
                          layout=args.layout, realtime=args.realtime, progress=args.progress,
                          autostart=args.autostart, gui=args.gui, context=context,
                          tick_times=args.tick_times, snapshot_times=args.snapshot_times,
                          animation_fps=args.animation)
        except (ParameterError, ConfigError, OptionError, ValueError) as exc:
            return fail(PROG, str(exc))
        executor = make_executor(context)
        executor.add_node(sim.node)
        sim.log.info(f"up: scenario '{scenario.name}', {sim.n_legs} legs, {sim.total_ticks} ticks; "
                     f"{'autostart' if args.autostart else 'waiting for ' + SIM_START}")
        spin_until(executor, lambda: stop.stopped or sim.done, context=context)
        if not sim.done and sim.state == "running":
            sim.finish(interrupted=True)
        # let the 'finished' status reach the launcher before the node goes away
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        shutdown(executor, [sim.destroy] if sim is not None else [], context)
    if sim is None:
        return 1
    return 0 if sim.state == "finished" or stop.stopped else 1


if __name__ == "__main__":
    exit_process(main())   # no interpreter teardown (common.exit_process)
