"""Faults in the processes layout, one short run per kind (docs/graph.md, "Failure model"):

* a leg node killed (kill -9 by the scenario's fault entry) is restarted -- the warm spare
  becomes it --, rebuilds its automaton and rejoins at its planned tick: the run
  completes, the summary counts the fault, and the trajectory is the direct layout's for
  the same scenario;
* a leg lost for good (``--disable-leg``): the others walk on, the same as direct;
* hostile LegCommands (NaN, out of range, another leg's id, stamps from the past and
  the future, duplicates) and broken LegStates / fore positions (a LegCommand carrying a
  non-finite tip, on a fore leg's command topic) sent from outside the graph: refused,
  counted in the summary, the trajectory unchanged;
* a flood on /fcp/teleop and /cmd_vel: refused beyond the rate, counted, the trajectory
  unchanged;
* the operator killed from outside: restarted with the command in force, trajectory
  unchanged; the simulator killed: one line naming it, exit 1, nothing left running.
"""
from __future__ import annotations

import json
import math
import signal
import threading
import time
from pathlib import Path

import psutil
import pytest
from rosproc import LOCKSTEP_ARGS

pytestmark = pytest.mark.ros

DURATION_S = 2.0
BASE = """\
name: faults
duration_s: 30.0
terrain: {type: flat}
commands:
  - {t: 0.0, command: forward}
"""


def scenario(tmp_path: Path, faults: str = "") -> Path:
    path = tmp_path / "faults.yaml"
    path.write_text(BASE + (f"faults:\n{faults}" if faults else ""))
    return path


def launch(procs, tmp_path, scen, *extra, layout="processes", name="launch", duration=DURATION_S):
    run_dir = tmp_path / f"run-{name}"
    return procs.start_module("fcp_gait_ros.launch.cli", "--layout", layout, "--scenario", scen,
                              "--duration", duration, "--run-dir", run_dir, *LOCKSTEP_ARGS, *extra,
                              name=name, timeout=240), run_dir


def finish(launcher, run_dir, rc_expected=0) -> dict:
    rc = launcher.wait(240)
    out = launcher.output()
    assert rc == rc_expected, out
    return json.loads((run_dir / "summary.json").read_text())


def direct_sha(procs, tmp_path, scen, *extra, duration=DURATION_S) -> str:
    launcher, run_dir = launch(procs, tmp_path, scen, *extra, layout="direct", name="direct", duration=duration)
    return finish(launcher, run_dir)["trajectory_sha256"]


def test_a_killed_leg_is_restarted_and_rejoins_at_its_planned_tick(procs, tmp_path):
    scen = scenario(tmp_path, "  - {t: 0.6, fault: kill, node: L5, rejoin_after_s: 0.5}\n")
    launcher, run_dir = launch(procs, tmp_path, scen)
    summary = finish(launcher, run_dir)
    out = launcher.output()
    assert "leg_L5 (pid" in out and "killed (SIGKILL)" in out and "restarted as pid" in out, out
    fault = summary["faults"][0]
    assert (fault["node"], fault["fault"], fault["tick_failed"], fault["tick_rejoined"]) == ("leg_L5", "kill", 60, 110)
    assert fault["missed_ticks"] == 50 and fault["commands_held"] == 50 and fault["wall_out_s"] > 0
    restart = summary["restarts"][0]
    assert restart["node"] == "/fcp/leg_L5" and summary["deadline_misses"] == 0
    # the warm spare became L5: its pid, its output in L5's one log, and the next spare started
    assert restart["spare"] is True and "restarted as pid" in out and ", the warm spare (killed by plan" in out
    assert "and the warm spare forked by the fork server" in out, out     # the first spare: forked
    assert summary["warm_spare"] == {"started": 2, "used": 1, "died": 0}
    log = (run_dir / "logs" / "leg_L5.log").read_text()
    assert f"the warm spare (pid {restart['new_pid']}) takes over" in log, log
    assert f"the warm spare (pid {restart['new_pid']}, waiting" in log and "becomes L5: L5 --scenario" in log
    assert "joined late: automaton rebuilt" in log
    assert not (run_dir / "logs" / "spare-1.log").exists() and (run_dir / "logs" / "spare-2.log").exists()
    assert not summary["fallen"] and summary["ticks"] == 200
    assert summary["trajectory_sha256"] == direct_sha(procs, tmp_path, scen)      # reproducible


def test_a_lost_leg_is_lifted_and_the_others_walk_on(procs, tmp_path):
    scen = scenario(tmp_path)
    launcher, run_dir = launch(procs, tmp_path, scen, "--disable-leg", "L5")
    summary = finish(launcher, run_dir)
    assert "started 22 processes: 21 nodes and a warm spare" in launcher.output()   # L5 never starts
    fault = summary["faults"][0]
    assert (fault["node"], fault["fault"], fault["tick_failed"], fault["tick_rejoined"]) == ("leg_L5", "lost", 0, None)
    assert fault["commands_held"] == 200 and not summary["fallen"]
    assert summary["forward_m"] > 0.3
    assert summary["trajectory_sha256"] == direct_sha(procs, tmp_path, scen, "--disable-leg", "L5")


class Hostile:
    """A node outside the graph that sends it bad messages while it runs."""

    def __init__(self, context):
        import rclpy

        from fcp_gait_msgs.msg import LegCommand, LegState
        from fcp_gait_ros.ros.topics import qos
        self.node = rclpy.create_node("hostile", context=context, start_parameter_services=False)
        # the simulator's checks: on the end leg's command topic, which no leg reads
        self.cmd = self.node.create_publisher(LegCommand, "/fcp/leg_L10/command", qos())
        self.state = self.node.create_publisher(LegState, "/fcp/leg_R4/state", qos())
        # L6 reads L5's position out of L5's command (sim.fore_position: in_command)
        self.fore = self.node.create_publisher(LegCommand, "/fcp/leg_L5/command", qos())
        self.types = LegCommand, LegState

    def messages(self, tick: int):
        LegCommand, LegState = self.types
        dt = 10_000_000

        def cmd(t=tick, seg=10, side=0, q=(0.0, 0.5, -1.0), stamp=None):
            m = LegCommand()
            m.tick, m.segment, m.side, m.mode = t, seg, side, 4
            m.desired_joint_angles, m.desired_tip_position = list(q), [0.0, 0.4, 0.2]
            ns = t * dt if stamp is None else stamp
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
            return self.cmd, m
        yield cmd(q=(math.nan, 0.5, -1.0))                        # NaN target
        yield cmd(q=(0.0, 9.0, -1.0))                             # out of range
        yield cmd(seg=4)                                           # another leg's id
        yield cmd(t=max(0, tick - 5))                              # from the past
        yield cmd(t=tick + 5)                                      # from the future
        yield cmd(stamp=(tick + 3) * dt)                           # stamp and tick disagree
        s = LegState()                                             # a state that is not for R4
        s.tick, s.segment, s.side = tick + 1, 2, 1
        s.trunk_pose.orientation.w = 1.0
        s.header.stamp.sec, s.header.stamp.nanosec = divmod((tick + 1) * dt, 10**9)
        yield self.state, s
        f = LegCommand()                                           # a non-finite point from "L5" (and a
        f.tick, f.segment, f.side, f.mode = tick, 5, 0, 4          # non-finite target: the simulator too
        f.desired_joint_angles = [math.nan, 0.5, -1.0]             # refuses it)
        f.tip_position, f.contact_point, f.propulsion_distance = [math.inf, 0.0, 0.0], [math.nan, 0.0, 0.0], 0.008
        f.header.stamp.sec, f.header.stamp.nanosec = divmod(tick * dt, 10**9)
        yield self.fore, f


def _spin_hostile(context, hostile, stop, sent, clock_ticks):
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(hostile.node)
    while not stop.is_set():
        ex.spin_once(timeout_sec=0.02)
        k = clock_ticks[-1] if clock_ticks else None
        if k is not None and k > 5 and (not sent or sent[-1] + 7 <= k):
            for pub, msg in hostile.messages(k):
                pub.publish(msg)
            sent.append(k)
    ex.shutdown()


def test_hostile_messages_are_refused_counted_and_change_nothing(procs, tmp_path, rclpy_context):
    from rosgraph_msgs.msg import Clock

    from fcp_gait_ros.ros.topics import CLOCK, qos
    scen = scenario(tmp_path)
    hostile = Hostile(rclpy_context)
    ticks: list[int] = []
    hostile.node.create_subscription(Clock, CLOCK, lambda m: ticks.append(m.clock.sec * 100 + m.clock.nanosec // 10**7),
                                     qos())
    stop, sent = threading.Event(), []
    spinner = threading.Thread(target=_spin_hostile, args=(rclpy_context, hostile, stop, sent, ticks), daemon=True)
    spinner.start()
    try:
        launcher, run_dir = launch(procs, tmp_path, scen, "--realtime")
        summary = finish(launcher, run_dir)
    finally:
        stop.set()
        spinner.join(5)
        hostile.node.destroy_node()
    assert len(sent) >= 5, sent
    rejected = summary["rejected_messages"]
    sim = rejected["/fcp/simulator"]
    for reason in ("non-finite target", "joint target out of range", "wrong leg id", "stamp from the past",
                   "stamp from the future", "stamp does not match the tick"):
        assert sim.get(f"command: {reason}", 0) >= 1, sim
    assert rejected["/fcp/leg_R4"].get("state: state not for this leg", 0) >= 1, rejected
    assert sum(v for k, v in rejected["/fcp/leg_L6"].items() if k.startswith("fore:")) >= 1, rejected
    assert summary["deadline_misses"] == 0 and not summary["fallen"]
    assert summary["trajectory_sha256"] == direct_sha(procs, tmp_path, scen)


def test_a_teleop_flood_is_refused_beyond_the_rate_and_changes_nothing(procs, tmp_path, rclpy_context):
    import rclpy
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    from fcp_gait_ros.ros.topics import CMD_VEL, TELEOP, qos
    scen = scenario(tmp_path)
    node = rclpy.create_node("flood", context=rclpy_context, start_parameter_services=False)
    words, twists = node.create_publisher(String, TELEOP, qos()), node.create_publisher(Twist, CMD_VEL, qos())
    launcher, run_dir = launch(procs, tmp_path, scen, "--realtime", duration=4.0)
    try:
        launcher.wait_for_output("starting the simulation", timeout=150)
        forward = Twist()
        forward.linear.x = 0.5                                    # forward, the command in force
        sent, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < 2.5 and launcher.running:  # 1000 messages/s on each topic
            for i in range(10):
                words.publish(String(data="forward" if i % 2 else "jump"))
                twists.publish(forward)
                sent += 1
            time.sleep(0.01)
        summary = finish(launcher, run_dir)
    finally:
        node.destroy_node()
    assert sent >= 1000
    op = summary["rejected_messages"]["/fcp/operator"]
    assert op.get("teleop: flood", 0) > sent // 2, op              # most of the flood refused
    assert op.get("teleop: invalid", 0) >= 1                        # "jump" within the rate
    assert summary["deadline_misses"] == 0 and not summary["fallen"]
    assert summary["trajectory_sha256"] == direct_sha(procs, tmp_path, scen, duration=4.0)


def _children(launcher_pid: int, marker: str) -> psutil.Process:
    for k in psutil.Process(launcher_pid).children(recursive=True):
        if marker in " ".join(k.cmdline()):
            return k
    raise AssertionError(f"no child running {marker}")


def test_a_killed_operator_comes_back_with_the_command_in_force(procs, tmp_path):
    scen = scenario(tmp_path)
    launcher, run_dir = launch(procs, tmp_path, scen, "--realtime", duration=6.0)
    launcher.wait_for_output("starting the simulation", timeout=150)
    time.sleep(1.5)
    _children(launcher.pid, "fcp_gait_ros.ros.operator_node").send_signal(signal.SIGKILL)
    summary = finish(launcher, run_dir)
    out = launcher.output()
    assert "/fcp/operator (pid" in out and "restarted as pid" in out, out
    log = (run_dir / "logs" / "operator.log").read_text()
    assert "--restore" in log and "restored the command in force: forward (sequence 0" in log, log
    assert summary["restarts"][0]["node"] == "/fcp/operator"
    # the first legs held the operator's last steering while it was gone: the same values
    assert summary["trajectory_sha256"] == direct_sha(procs, tmp_path, scen, duration=6.0)


def test_a_dead_simulator_ends_the_run_with_one_line_and_stops_everything(procs, tmp_path):
    scen = scenario(tmp_path)
    bag = tmp_path / "run.mcap"
    launcher, run_dir = launch(procs, tmp_path, scen, "--realtime", "--record", bag, duration=20.0)
    launcher.wait_for_output("starting the simulation", timeout=150)
    time.sleep(1.0)
    kids = psutil.Process(launcher.pid).children(recursive=True)
    _children(launcher.pid, "fcp_gait_ros.ros.sim_node").send_signal(signal.SIGKILL)
    rc = launcher.wait(60)
    out = launcher.output()
    assert rc == 1, out
    lines = [ln for ln in out.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "the simulator (/fcp/simulator, pid" in lines[0] and "SIGKILL" in lines[0], out
    assert "every node stopped" in lines[0] and "bag" in lines[0]
    end = time.monotonic() + 15
    while time.monotonic() < end and any(k.is_running() and k.status() != psutil.STATUS_ZOMBIE for k in kids):
        time.sleep(0.1)
    assert not [k.pid for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:                                # closed by the recorder: complete
        assert reader.message_count > 0


def test_a_leg_killed_from_outside_rejoins_with_messages_on_change(procs, tmp_path):
    """No fault plan: the messages stay on change.  The restarted leg sends everything
    after its first tick and gets its neighbours' latest Contact and In-Mode-4 from the
    transient-local history; the run walks on.  With --no-spare: a fresh process (the
    restart without a warm spare)."""
    scen = scenario(tmp_path)
    launcher, run_dir = launch(procs, tmp_path, scen, "--realtime", "--no-spare", duration=6.0)
    launcher.wait_for_output("starting the simulation", timeout=150)
    time.sleep(2.0)
    _children(launcher.pid, "fcp_gait_ros.ros.leg_node L5 ").send_signal(signal.SIGKILL)
    summary = finish(launcher, run_dir)
    out = launcher.output()
    assert "/fcp/leg_L5 (pid" in out and "restarted as pid" in out, out
    assert "started 22 processes (logs" in out and summary["restarts"][0]["spare"] is False
    assert "warm_spare" not in summary and not list((run_dir / "logs").glob("spare-*.log"))
    log = (run_dir / "logs" / "leg_L5.log").read_text()
    assert "joined late: automaton rebuilt" in log and "warm spare" not in log, log
    for name in ("rear", "partner"):                 # L6's Contact and R5's In-Mode-4 were there at once
        assert f"no {name} message" not in log, log
    assert summary["ticks"] == 600 and not summary["fallen"] and summary["forward_m"] > 0.5
    assert summary["lockstep_messages"]["ratio"] < 0.7                # on change throughout
    # nothing refused but at most a command of the restarted leg for a tick the simulator had
    # already ended without it (its first state may be an old one)
    refused = {f"{node} {what}": n for node, counts in summary["rejected_messages"].items() for what, n in counts.items()}
    assert set(refused) <= {"/fcp/simulator command: stamp from the past"}, refused
