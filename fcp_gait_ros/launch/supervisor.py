"""The launcher's side of a ROS run: child processes and the supervising node.

:class:`Children` starts each node as its own OS process (own process group, output
to ``<run>/logs/<name>.log``, ``FCP_PARENT_PID`` so the child dies with the launcher
via PR_SET_PDEATHSIG), notices a child that dies, and stops them all (SIGINT, then
SIGTERM, then SIGKILL, by process group).

:class:`Supervisor` is the launcher's rclpy node ``/fcp/launcher``:

1. readiness barrier: every expected node has announced on ``/fcp/ready`` that its
   lockstep endpoints are matched, and the launcher's own teleop/start publishers and
   /clock subscription are matched (and the recorder subscribed to every topic);
2. sends the scenario's t=0 command on ``/fcp/teleop`` and waits until
   ``/fcp/operator/status`` shows it;
3. sends ``/fcp/simulator/start``;
4. sends every later scheduled command ahead of its tick as ``word@TICK`` (when /clock
   reaches TICK - SCHEDULE_LEAD_TICKS); the operator applies it when it answers
   /clock(TICK), so the command takes effect exactly at its tick, as in the direct
   layout.  It checks the tick the operator reports (``since_tick``) and counts any slip;
5. shows progress (sim time, RTF, distance of the head) from /clock and the trunk poses;
6. ends when the simulator reports ``finished``.

It also keeps what the graph needs to survive its nodes (docs/graph.md, "Failure model"):
the latched command of the operator (``/fcp/operator/command``, transient local), which it
republishes as a transient-local writer of its own so that a restarted operator finds it;
every node's latest counts of refused messages (``/fcp/rejections``) for the summary; the
PIDs nodes announce on ``/fcp/ready`` (a restarted node announces again); and it calls
``clock_hooks`` with every /clock tick (the launcher's fault injector).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

from fcp_gait_ros.core.lockstep import position_in_command
from fcp_gait_ros.core.operator_logic import Operator, parse_input
from fcp_gait_ros.ros import cdr
from fcp_gait_ros.ros.spare import READY_TEXT
from fcp_gait_ros.ros.topics import (
    CLOCK,
    FAULTS,
    NAMESPACE,
    OPERATOR_COMMAND,
    OPERATOR_STATUS,
    READY,
    REJECTIONS,
    SIM_START,
    SIM_STATUS,
    TELEOP,
    TRUNK_POSES,
    graph_spec,
    latched_qos,
    qos,
    ready_qos,
)
from fcp_gait_ros.sim.progress import Progress

__all__ = ["Child", "Children", "Supervisor", "tail", "SCHEDULE_LEAD_TICKS"]

#: A scheduled command goes out as ``word@TICK`` when /clock reaches TICK minus this: the
#: operator holds it and applies it exactly at TICK (ros/operator_node.py), so it only
#: has to arrive before /clock(TICK) does -- ten ticks of margin, not a race.
SCHEDULE_LEAD_TICKS = 10


def tail(path: Path, lines: int = 12) -> str:
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return "<no log>"
    text = text.replace("\r", "\n")
    out = [ln for ln in text.splitlines() if ln.strip()][-lines:]
    return "\n".join("    " + ln for ln in out) if out else "    <empty log>"


def describe_exit(code: int | None) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"exit code {code} (killed by {signal.Signals(-code).name})"
        except ValueError:
            return f"exit code {code}"
    return f"exit code {code}"


class Child:
    def __init__(self, name: str, node: str, argv: list[str], popen: subprocess.Popen, log_path: Path, log_file,
                 role: str = ""):
        self.name, self.node, self.argv, self.popen = name, node, argv, popen
        self.log_path, self._log_file = log_path, log_file
        self.expected_exit = False
        self.role = role                  # sim | operator | leg | recorder
        self.planned = None               # the plan's outage that killed it (launch/faults.py)
        self.pids: list[int] = [popen.pid]

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def close_log(self, stdin: bool = True) -> None:
        """Close the launcher's handle of the log (and, with ``stdin``, the stdin pipe of a spare)."""
        for f in (self._log_file, self.popen.stdin if stdin else None):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # killpg(0) succeeds for zombies too: look for a live member
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        rest = stat[stat.rfind(")") + 2:].split()
        if len(rest) >= 3 and int(rest[2]) == pgid and rest[0] not in ("Z", "X"):
            return True
    return False


class Children:
    """The launcher's child processes (processes layout)."""

    def __init__(self, log_dir: Path, env: dict[str, str]):
        self.log_dir = Path(log_dir)
        self.env = dict(env)
        self.env["FCP_PARENT_PID"] = str(os.getpid())
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        self.children: list[Child] = []

    def start(self, name: str, node: str, argv: Sequence[str], role: str = "", stdin_pipe: bool = False) -> Child:
        """``stdin_pipe``: the child's stdin is a pipe from the launcher (a warm spare
        waits there for its hand-over); else /dev/null."""
        log_path, log_file = self._new_log(name, argv)
        popen = subprocess.Popen(list(map(str, argv)), stdout=log_file, stderr=subprocess.STDOUT,
                                 stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL, env=self.env,
                                 start_new_session=True)
        child = Child(name, node, list(map(str, argv)), popen, log_path, log_file, role)
        self.children.append(child)
        return child

    def start_forked(self, name: str, node: str, argv: Sequence[str], fork, role: str = "") -> Child:
        """Like :meth:`start`, but the process comes from ``fork(log_path)`` (a leg from
        the fork server, launch/forkserver.py: its own session, output appended to the
        log); ``argv`` is the command line a fresh start of it would have (restarts use it)."""
        log_path, log_file = self._new_log(name, argv)
        try:
            popen = fork(log_path)
        except BaseException:
            log_file.close()
            raise
        child = Child(name, node, list(map(str, argv)), popen, log_path, log_file, role)
        self.children.append(child)
        return child

    def _new_log(self, name: str, argv: Sequence[str]):
        """``<log_dir>/<name>.log``, new, its first line the command line; (path, open file)."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        log_file = open(log_path, "wb")
        log_file.write((" ".join(map(str, argv)) + "\n").encode())
        log_file.flush()
        return log_path, log_file

    def restart(self, child: Child, argv: Sequence[str] | None = None, note: str = "") -> Child:
        """Start ``child`` again (same name and log, appended; ``argv``: new arguments)."""
        if argv is not None:
            child.argv = list(map(str, argv))
        child.close_log()
        log_file = open(child.log_path, "ab")
        log_file.write(f"---- restarted{': ' + note if note else ''} ----\n{' '.join(child.argv)}\n".encode())
        log_file.flush()
        child.popen = subprocess.Popen(child.argv, stdout=log_file, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, env=self.env, start_new_session=True)
        child._log_file = log_file
        child.planned = None
        child.expected_exit = False
        child.pids.append(child.popen.pid)
        return child

    def adopt(self, child: Child, spare: Child, line: bytes, note: str = "") -> bool:
        """The exited ``child`` becomes the running process ``spare`` (a warm spare,
        launch/spare.py): ``line`` (its hand-over) written to the spare's stdin, which is then
        closed; the spare's output so far appended to the child's log, to which the spare
        writes from then on (it redirects its own output); the spare's log removed once
        copied (kept if the spare had not yet said it was ready: it may still write there).
        False, with a line in the child's log, if the spare is gone (restart it afresh)."""
        child.close_log()
        log_file = open(child.log_path, "ab")
        log_file.write(f"---- restarted{': ' + note if note else ''}; the warm spare (pid {spare.pid}) "
                       f"takes over; its output before: ----\n".encode())
        spare.close_log(stdin=False)
        try:
            before = spare.log_path.read_bytes()
        except OSError:
            before = b""
        log_file.write(before if before.endswith(b"\n") or not before else before + b"\n")
        log_file.flush()
        try:
            spare.popen.stdin.write(line)
            spare.popen.stdin.flush()
            spare.popen.stdin.close()
        except OSError:                               # BrokenPipeError: it died just now
            try:
                spare.popen.stdin.close()
            except OSError:
                pass
            log_file.write(f"---- the warm spare (pid {spare.pid}) is gone; started afresh ----\n".encode())
            log_file.close()
            return False
        if READY_TEXT.encode() in before:             # nothing more before the hand-over (ros/leg_node.py)
            spare.log_path.unlink(missing_ok=True)
        else:
            log_file.write(f"---- (the spare was not ready yet: more of its output in {spare.log_path}) ----\n"
                           .encode())
            log_file.flush()
        child.popen, child._log_file = spare.popen, log_file
        child.planned = None
        child.expected_exit = False
        child.pids.append(spare.popen.pid)
        self.forget(spare)
        return True

    def forget(self, child: Child) -> None:
        """No longer one of the children (a spare that became a leg, or died)."""
        child.expected_exit = True
        if child in self.children:
            self.children.remove(child)
        if child.poll() is not None:
            child.close_log()

    def dead(self) -> list[Child]:
        """Children that exited and were not expected to."""
        return [c for c in self.children if not c.expected_exit and c.poll() is not None]

    def by_name(self, name: str) -> Child | None:
        for c in self.children:
            if c.name == name:
                return c
        return None

    def stop_all(self, sigint_grace: float = 5.0, sigterm_grace: float = 3.0,
                 last: Sequence[str] = ()) -> list[str]:
        """Stop every child (the ones named in ``last`` after the others); returns a line
        per child that needed SIGTERM or SIGKILL, or that its shutdown alarm ended."""
        notes: list[str] = []
        first = [c for c in self.children if c.name not in last]
        later = [c for c in self.children if c.name in last]
        for group in (first, later):
            if not group:
                continue
            for c in group:
                c.expected_exit = True
            pending = list(group)
            for sig, grace in ((signal.SIGINT, sigint_grace), (signal.SIGTERM, sigterm_grace),
                               (signal.SIGKILL, 5.0)):
                pending = [c for c in pending if c.poll() is None or _group_alive(c.pid)]
                if not pending:
                    break
                if sig != signal.SIGINT:
                    notes.extend(f"{c.name} (pid {c.pid}) ignored the previous signal: sending {sig.name}"
                                 for c in pending)
                for c in pending:
                    try:
                        os.killpg(c.pid, sig)
                    except ProcessLookupError:
                        pass
                deadline = time.monotonic() + grace
                while time.monotonic() < deadline:
                    pending = [c for c in pending if c.poll() is None or _group_alive(c.pid)]
                    if not pending:
                        break
                    time.sleep(0.02)
        for c in self.children:
            c.poll()
            c.close_log()
        # ros/common.py shutdown: the alarm that ends a node whose tear-down blocked
        notes.extend(f"{c.name} (pid {c.pid}) hung in its tear-down and was ended by its shutdown alarm (SIGALRM)"
                     for c in first + later if c.poll() == -signal.SIGALRM)
        return notes


class Supervisor:
    """The launcher's node; drive=True when this launcher runs the simulator (it gates
    the first tick and sends the schedule), False for a launcher of a subset of nodes
    on another host (it only watches for the end of the run)."""

    def __init__(self, context, cfg, *, expected_nodes: Sequence[str], schedule: Sequence[tuple[int, str]],
                 total_ticks: int, drive: bool = True, quiet: bool = False,
                 recorder_node: str | None = None, startup_timeout_s: float = 120.0,
                 out=None, clock_hooks: Sequence = ()):
        # rclpy and the ROS messages only for the node: launch.cli imports this module (Children,
        # describe_exit) in every layout, the direct one without ROS
        from geometry_msgs.msg import PoseArray
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Empty, String
        self.node = node = Node("launcher", namespace=NAMESPACE, context=context,
                                start_parameter_services=False)
        self.log = node.get_logger()
        self.out = out if out is not None else sys.stderr
        self.cfg, self.drive, self.quiet = cfg, drive, quiet
        self.expected = set(expected_nodes)
        self.total_ticks = total_ticks
        self.stamps = cdr.StampMaker(cfg.sim.control_dt_s)
        self.dt = cfg.sim.control_dt_s
        q = qos()
        self.pub_teleop = node.create_publisher(String, TELEOP, q)
        self.pub_start = node.create_publisher(Empty, SIM_START, q)
        self.sub_ready = node.create_subscription(String, READY, self._on_ready,
                                                  ready_qos(depth=max(100, 4 * len(self.expected))))
        self.sub_sim = node.create_subscription(String, SIM_STATUS, self._on_sim_status, q)
        self.sub_op = node.create_subscription(String, OPERATOR_STATUS, self._on_op_status, q)
        self.sub_clock = node.create_subscription(Clock, CLOCK, self._on_clock, q)
        self.sub_poses = node.create_subscription(PoseArray, TRUNK_POSES, self._on_poses, q)
        # what the graph needs to survive its nodes (module docstring)
        self.clock_hooks = list(clock_hooks)
        self.rejections: dict[str, dict[str, int]] = {}
        self.sub_rejections = node.create_subscription(String, REJECTIONS, self._on_rejections,
                                                       ready_qos(depth=max(100, 4 * len(self.expected))))
        self.operator_command: str | None = None
        self.pub_command = node.create_publisher(String, OPERATOR_COMMAND, latched_qos())
        self.sub_command = node.create_subscription(String, OPERATOR_COMMAND, self._on_operator_command,
                                                    latched_qos())
        self.announcements: list[tuple[str, int, float]] = []    # (node, pid, monotonic time)
        self.pub_faults = node.create_publisher(String, FAULTS, q)
        self._String = String
        self._Empty = Empty
        self.ready_nodes: dict[str, int] = {}
        self.sim_status: dict = {}
        self.op_status: dict | None = None
        self.phase = "waiting"
        self.error: str | None = None
        self.t_begin = time.monotonic()
        self.t_ready: float | None = None
        self.startup_timeout_s = startup_timeout_s
        self.recorder_node = recorder_node
        self.tick: int | None = None
        self.head_x0: float | None = None
        self.head_dx = 0.0
        self.progress = None
        self._tty = hasattr(self.out, "isatty") and self.out.isatty()
        # schedule: (tick, word); tick-0 words go before the first tick
        sched = sorted(schedule)
        self.initial = [w for t, w in sched if t <= 0]
        self.pending = deque((t, w) for t, w in sched if 0 < t < total_ticks)
        # what the operator must report (sequence -> (tick, word)), from a local twin of its logic
        twin = Operator(cfg)
        self._expected_seq: dict[int, tuple[int, str]] = {}
        for t, w in sched:
            if twin.apply(parse_input(w)):
                self._expected_seq[twin.sequence] = (max(t, 0), twin.command.name.lower())   # the word it reports
        self.slips: list[str] = []
        self.live_input = False
        self.sent: list[tuple[int, str, int | None]] = []    # (scheduled tick, word, clock tick when sent)
        self._initial_baseline = 0
        self._initial_sent_at: float | None = None
        self._start_sent_at: float | None = None
        self._recorder_since: float | None = None
        self._last_wait_note = time.monotonic()

    # ------------------------------------------------------------------ callbacks
    def _on_ready(self, msg) -> None:
        try:
            info = json.loads(msg.data)
        except ValueError:
            return
        name, pid = info.get("node", "?"), info.get("pid", 0)
        self.ready_nodes[name] = pid
        self.announcements.append((name, pid, time.monotonic()))

    def _on_rejections(self, msg) -> None:
        try:
            info = json.loads(msg.data)
            self.rejections[str(info["node"])] = {str(k): int(v) for k, v in info["rejected"].items()}
        except (ValueError, KeyError, TypeError, AttributeError):
            self.log.warning("a /fcp/rejections message that is not the JSON of a node's counts; ignored")

    def _on_operator_command(self, msg) -> None:
        """Keep the operator's latched command and republish it as ours (module docstring)."""
        try:
            info = json.loads(msg.data)
        except ValueError:
            return
        if not isinstance(info, dict) or info.get("relayed_by"):
            return                                   # our own copy
        info["relayed_by"] = "launcher"
        self.operator_command = json.dumps(info)
        m = self._String()
        m.data = self.operator_command
        self.pub_command.publish(m)

    def _on_sim_status(self, msg) -> None:
        try:
            self.sim_status = json.loads(msg.data)
        except ValueError:
            return
        state = self.sim_status.get("state")
        if state in ("finished", "interrupted") and self.phase != "failed":
            self.phase = "finished" if state == "finished" else "interrupted"

    def _on_op_status(self, msg) -> None:
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        self.op_status = st
        seq = st.get("sequence")
        if self.live_input or seq not in self._expected_seq:
            return
        tick, word = self._expected_seq.pop(seq)
        since, command = st.get("since_tick"), st.get("command")
        if command != word or since is None or abs(since - tick) > 5:
            # someone else commands the robot (fcp-teleop, /cmd_vel): the schedule is no
            # longer the only input, stop comparing
            self.live_input = True
            self.say(f"live teleop input seen (operator: '{command}' from tick {since}); "
                     "this run is no longer comparable with the direct layout")
        elif since != tick:
            self.slips.append(f"'{word}' scheduled for tick {tick} took effect at tick {since}")
            self.log.warning("teleop schedule slip: " + self.slips[-1])

    def _on_clock(self, msg) -> None:
        k = self.stamps.tick_of(msg.clock)
        self.tick = k
        for hook in self.clock_hooks:
            hook(k)
        if self.drive:
            pending = self.pending
            while pending and pending[0][0] <= k + SCHEDULE_LEAD_TICKS:
                tick, word = pending.popleft()
                self._send(f"{word}@{tick}")
                self.sent.append((tick, word, k))
                if tick <= k:
                    self.slips.append(f"'{word}' for tick {tick} sent late, at tick {k}")
        if self.progress is not None:
            self.progress.update(k * self.dt, self.head_dx)

    def _on_poses(self, msg) -> None:
        if msg.poses:
            x = msg.poses[0].position.x
            if self.head_x0 is None:
                self.head_x0 = x
            self.head_dx = x - self.head_x0

    def notice_exit(self, node: str) -> None:
        """Tell the graph that ``node`` exited (unplanned): nobody waits for it any more."""
        m = self._String()
        m.data = json.dumps({"node": node, "event": "exited"})
        self.pub_faults.publish(m)

    def _send(self, word: str) -> None:
        m = self._String()
        m.data = word
        self.pub_teleop.publish(m)

    def say(self, text: str) -> None:
        if not self.quiet:
            if self.progress is not None and self._tty:
                self.out.write("\n")
            print(f"fcp-launch: {text}", file=self.out, flush=True)

    # ------------------------------------------------------------------ start-up
    def missing_nodes(self) -> list[str]:
        return sorted(self.expected - set(self.ready_nodes))

    def _own_missing(self) -> list[str]:
        out = []
        if self.drive:
            if self.pub_teleop.get_subscription_count() < 1:
                out.append(f"{self.pub_teleop.topic_name} has no subscriber (operator)")
            if self.pub_start.get_subscription_count() < 1:
                out.append(f"{self.pub_start.topic_name} has no subscriber (simulator)")
            if self.sub_clock.get_publisher_count() < 1:
                out.append("/clock has no publisher (simulator)")
        if self.recorder_node:
            missing = self._unrecorded_topics()
            if missing:
                out.append(f"recorder not yet subscribed to {len(missing)} topics, e.g. {missing[0]}")
        return out

    def _unrecorded_topics(self) -> list[str]:
        topics = set()
        for spec in graph_spec(self.cfg.robot.segments, position_in_command(self.cfg)).values():
            topics.update(t for t, n in spec.publications.items())
        topics.discard("/fcp/simulator/start")
        out = []
        for t in sorted(topics):
            infos = self.node.get_subscriptions_info_by_topic(t)
            if not any(i.node_name == self.recorder_node for i in infos):
                out.append(t)
        return out

    def wait_report(self) -> str:
        """Why the start-up is still waiting (nodes not ready, and whether they are in the graph)."""
        present = {f"{ns.rstrip('/')}/{n}" for n, ns in self.node.get_node_names_and_namespaces()}
        parts = []
        missing = self.missing_nodes()
        absent = [m for m in missing if m not in present]
        unmatched = [m for m in missing if m in present]
        if absent:
            parts.append(f"not up: {', '.join(absent[:8])}{' ...' if len(absent) > 8 else ''}")
        if unmatched:
            parts.append(f"up, endpoints not matched yet: {', '.join(unmatched[:8])}"
                         f"{' ...' if len(unmatched) > 8 else ''}")
        parts.extend(self._own_missing())
        return "; ".join(parts) or "nothing"

    # ------------------------------------------------------------------ the state machine
    def poll(self) -> None:
        """Advance the start-up; called about every 0.1 s by the launcher's loop."""
        now = time.monotonic()
        if self.phase == "waiting":
            if self.missing_nodes() or self._own_missing():
                if now - self.t_begin > self.startup_timeout_s:
                    self.fail(f"the graph did not come up within {self.startup_timeout_s:.0f} s: {self.wait_report()}")
                elif now - self._last_wait_note > 15.0:
                    self._last_wait_note = now
                    self.say(f"still waiting for the graph ({now - self.t_begin:.0f} s): {self.wait_report()}")
                return
            if self.recorder_node and self._recorder_since is None:
                # the recorder's subscriptions are in the graph; give the publishers' side
                # of the matching a moment
                self._recorder_since = now
            if self._recorder_since is not None and now - self._recorder_since < 0.5:
                return
            self.t_ready = now
            self.say(f"all {len(self.expected)} nodes up and matched in {now - self.t_begin:.1f} s")
            if not self.drive:
                self.phase = "watching"
                return
            self.phase = "initial"
            self._initial_baseline = (self.op_status or {}).get("accepted", 0)
            for word in self.initial:
                self._send(word)
            self._initial_sent_at = now
            if not self.initial:
                self._start()
            return
        if self.phase == "initial":
            st = self.op_status or {}
            word = self.initial[-1]
            if st.get("accepted", 0) >= self._initial_baseline + len(self.initial) and st.get("command") == word:
                self.say(f"t=0 command '{word}' in force; starting the simulation")
                self._start()
            elif now - self._initial_sent_at > 10.0:
                self.fail(f"the operator did not confirm the t=0 command '{word}' within 10 s "
                          f"(last status: {self.op_status})")
            return
        if self.phase == "starting":
            if self.sim_status.get("state") == "running" or self.tick is not None:
                self.phase = "running"
            elif now - self._start_sent_at > 1.0:
                self._start_sent_at = now
                self.pub_start.publish(self._Empty())
            return

    def _start(self) -> None:
        # commands due within the first SCHEDULE_LEAD_TICKS go before the first tick
        while self.pending and self.pending[0][0] <= SCHEDULE_LEAD_TICKS:
            tick, word = self.pending.popleft()
            self._send(f"{word}@{tick}")
            self.sent.append((tick, word, None))
        self.phase = "starting"
        self._start_sent_at = time.monotonic()
        self.pub_start.publish(self._Empty())
        if not self.quiet:
            self.progress = Progress(self.total_ticks * self.dt, stream=self.out)

    def fail(self, message: str) -> None:
        if self.phase not in ("failed",):
            self.phase = "failed"
            self.error = message

    @property
    def over(self) -> bool:
        return self.phase in ("finished", "interrupted", "failed")

    def finish_progress(self) -> None:
        if self.progress is not None and self.tick is not None:
            self.progress.update((self.tick + 1) * self.dt, self.head_dx, force=True)
            self.progress = None

    def destroy(self) -> None:
        self.node.destroy_node()
