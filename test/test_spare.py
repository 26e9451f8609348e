"""The warm spare (launch/spare.py, ros/spare.py, ``fcp-leg --spare``): the hand-over line,
reading it without blocking a stop, which spare may become which leg, when the next
spare starts, a spare that dies, and ``Children.adopt`` (the spare becomes the leg's
process, its output in the leg's log).  The spare in a whole run: test_faults_ros.py."""
from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from fcp_gait_ros.launch.spare import MAX_SPARE_DEATHS, REPLACE_AFTER_S, WarmSpare, compatible, leg_arguments, spare_argv
from fcp_gait_ros.launch.supervisor import Children
from fcp_gait_ros.ros import spare as ros_spare
from fcp_gait_ros.ros.spare import READY_TEXT, HandoffError, LineReader, decode_handoff, encode_handoff

PY = "/usr/bin/python3"
ROS = ["--ros-args", "--params-file", "config/fcp_gait.yaml", "-p", "gait.kp:=500.0"]
LEG = [PY, "-u", "-m", "fcp_gait_ros.ros.leg_node", "L5", "--scenario", "run/scenario.yaml", *ROS]


# ---------------------------------------------------------------------- the hand-over line
def test_the_hand_over_line_carries_the_legs_arguments_and_log():
    line = encode_handoff(LEG[4:], Path("/run/logs/leg_L5.log"))
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    h = decode_handoff(line.rstrip(b"\n"))
    assert h.argv == tuple(LEG[4:]) and h.log == Path("/run/logs/leg_L5.log")
    assert h.module is None and h.stdin is False
    # the fork server's requests: the module to run, and whether stdin is the server's pipe
    h = decode_handoff(encode_handoff(["--spare"], "/run/logs/spare-1.log", "fcp_gait_ros.ros.leg_node", stdin=True))
    assert (h.argv, h.module, h.stdin) == (("--spare",), "fcp_gait_ros.ros.leg_node", True)


@pytest.mark.parametrize("line, text", [
    (b"L5", "not JSON"),
    (b"[1, 2]", "not a JSON object"),
    (b'{"argv": [], "log": "x.log"}', "'argv' must be a non-empty list"),
    (b'{"argv": ["L5", 3], "log": "x.log"}', "'argv' must be a non-empty list"),
    (b'{"argv": ["L5"]}', "'log' must be the path"),
    (b'{"argv": ["L5"], "log": "x.log", "module": 3}', "'module', if given, must be the name"),
    (b'{"argv": ["L5"], "log": "x.log", "stdin": "yes"}', "'stdin', if given, must be true or false"),
])
def test_a_broken_hand_over_line_is_refused_with_the_reason(line, text):
    with pytest.raises(HandoffError, match=text):
        decode_handoff(line)


def test_the_line_reader_waits_for_a_whole_line_and_stops_on_the_flag_or_eof():
    r, w = os.pipe()
    try:
        reader = LineReader(r, period_s=0.01)
        looks = []

        def stopped():
            looks.append(1)
            if len(looks) == 3:                      # the writer sends the line in two parts
                os.write(w, b'{"argv": ["L')
            if len(looks) == 6:
                os.write(w, b'5"], "log": "l"}\nrest')
            return len(looks) > 50
        assert reader.read(stopped) == b'{"argv": ["L5"], "log": "l"}'
        assert reader.read(lambda: True) is None     # the flag ends the wait ("rest" has no newline)
        os.close(w)
        w = None
        assert reader.read(lambda: False) is None    # EOF before a whole line
    finally:
        os.close(r)
        if w is not None:
            os.close(w)


def test_the_line_reader_refuses_an_endless_line(monkeypatch):
    monkeypatch.setattr(ros_spare, "MAX_LINE_BYTES", 100)
    r, w = os.pipe()
    try:
        os.write(w, b"x" * 200)
        with pytest.raises(HandoffError, match="longer than 100 bytes"):
            LineReader(r, period_s=0.01).read(lambda: False)
    finally:
        os.close(r)
        os.close(w)


# ---------------------------------------------------------------------- which spare for which leg
def test_a_spare_has_the_legs_interpreter_module_and_ros_arguments_only():
    assert leg_arguments(LEG) == LEG[4:]
    assert spare_argv(LEG) == [PY, "-u", "-m", "fcp_gait_ros.ros.leg_node", "--spare", *ROS]
    group = [PY, "-u", "-m", "fcp_gait_ros.ros.leg_node", "L1", "R1", *ROS]        # groups:2, no plan
    assert spare_argv(group) == spare_argv(LEG) and compatible(spare_argv(LEG), group)
    assert compatible(spare_argv(LEG), LEG)
    other = LEG[:-1] + ["gait.kp:=400.0"]                  # other parameters: its context would be wrong
    assert not compatible(spare_argv(LEG), other)
    assert not compatible(["/other/python"] + spare_argv(LEG)[1:], LEG)
    operator = [PY, "-u", "-m", "fcp_gait_ros.ros.operator_node", *ROS]
    assert leg_arguments(operator) is None and not compatible(spare_argv(LEG), operator)
    with pytest.raises(ValueError, match="not a leg process"):
        spare_argv(operator)


# ---------------------------------------------------------------------- the launcher's decisions
class FakeProcess:
    def __init__(self, name, argv, pid, role="", log_path=None):
        self.name, self.argv, self.pid, self.role = name, list(argv), pid, role
        self.log_path = log_path or Path(f"/run/logs/{name}.log")
        self.code = None

    def poll(self):
        return self.code


class FakeChildren:
    def __init__(self):
        self.children, self.next_pid, self.lines, self.fail_adopt = [], 100, [], False

    def start(self, name, node, argv, role="", stdin_pipe=False):
        assert stdin_pipe and role == "spare"
        self.next_pid += 1
        c = FakeProcess(name, argv, self.next_pid, role)
        self.children.append(c)
        return c

    def adopt(self, child, spare, line, note=""):
        if self.fail_adopt:
            return False
        self.lines.append((json.loads(line), note))
        child.pid = spare.pid
        self.forget(spare)
        return True

    def forget(self, child):
        if child in self.children:
            self.children.remove(child)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_dead_leg_is_handed_to_the_spare_and_the_next_spare_waits_for_its_announcement():
    ch, clock, said = FakeChildren(), Clock(), []
    ws = WarmSpare(ch, spare_argv(LEG), said.append, clock=clock)
    first = ws.start()
    assert first.argv == spare_argv(LEG) and first.name == "spare-1"
    leg = FakeProcess("leg_L5", LEG, pid=7, role="leg")
    assert ws.take(leg, note="exit code -9; killed by plan (faults[0])")
    (info, note), = ch.lines
    assert info == {"argv": LEG[4:], "log": str(leg.log_path.resolve())} and "faults[0]" in note
    assert leg.pid == first.pid and ws.current is None and first not in ch.children
    # no spare now: the next dead leg is restarted afresh
    assert not ws.take(FakeProcess("leg_R2", LEG, pid=8, role="leg"))
    # the next spare starts once the leg it became has announced itself ...
    assert ws.poll(lambda pid: False) is None
    second = ws.poll(lambda pid: pid == first.pid)
    assert second is not None and second.name == "spare-2" and ws.current is second
    assert ws.poll(lambda pid: True) is None                         # one spare at a time
    assert ws.report == {"started": 2, "used": 1, "died": 0}
    assert said == [f"started the next warm spare (pid {second.pid}; log {second.log_path})"]


def test_the_next_spare_starts_at_the_latest_some_seconds_after_the_hand_over():
    ch, clock = FakeChildren(), Clock()
    ws = WarmSpare(ch, spare_argv(LEG), lambda s: None, clock=clock)
    ws.start()
    assert ws.take(FakeProcess("leg_L5", LEG, pid=7, role="leg"))
    clock.t = REPLACE_AFTER_S - 0.1
    assert ws.poll(lambda pid: False) is None
    clock.t = REPLACE_AFTER_S
    assert ws.poll(lambda pid: False) is not None


def test_a_spare_that_is_dead_or_incompatible_is_not_used():
    ch = FakeChildren()
    ws = WarmSpare(ch, spare_argv(LEG), lambda s: None)
    assert not ws.take(FakeProcess("leg_L5", LEG, pid=7, role="leg"))   # none started
    spare = ws.start()
    assert not ws.take(FakeProcess("leg_L5", LEG[:-1] + ["gait.kp:=1.0"], pid=7, role="leg"))
    spare.code = -9
    assert not ws.take(FakeProcess("leg_L5", LEG, pid=7, role="leg"))
    spare.code = None
    ch.fail_adopt = True                                               # its stdin broke just now
    assert not ws.take(FakeProcess("leg_L5", LEG, pid=7, role="leg")) and ws.current is spare
    assert ws.report["used"] == 0 and not ch.lines


def test_a_spare_that_dies_is_replaced_a_few_times_then_restarts_are_cold():
    ch, said = FakeChildren(), []
    ws = WarmSpare(ch, spare_argv(LEG), said.append)
    spare = ws.start()
    for _ in range(MAX_SPARE_DEATHS):
        spare.code = 1
        new = ws.died(spare)
        assert new is not None and ws.current is new and spare not in ch.children
        assert said[-1].startswith(f"the warm spare (pid {spare.pid}) exited with exit code 1") \
            and said[-1].endswith(f"started another (pid {new.pid})")
        spare = new
    spare.code = 1
    assert ws.died(spare) is None and ws.current is None and ch.children == []
    assert "no more spares" in said[-1]
    assert not ws.take(FakeProcess("leg_L5", LEG, pid=7, role="leg"))
    assert ws.report == {"started": MAX_SPARE_DEATHS + 1, "used": 0, "died": MAX_SPARE_DEATHS + 1}


# ---------------------------------------------------------------------- Children.adopt
FAKE_SPARE = f"""
import json, os, sys, time
print("fake-spare {READY_TEXT}", flush=True)
h = json.loads(sys.stdin.readline())
fd = os.open(h["log"], os.O_WRONLY | os.O_APPEND)
os.dup2(fd, 1)
print("became " + " ".join(h["argv"]), flush=True)
time.sleep(float(h["argv"][-1]))
"""


def _wait(cond, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_children_adopt_makes_the_spare_the_legs_process_with_one_log(tmp_path):
    ch = Children(tmp_path / "logs", dict(os.environ))
    try:
        leg = ch.start("leg_L5", "/fcp/leg_L5", [sys.executable, "-c", "print('leg output')"], role="leg")
        spare = ch.start("spare-1", "the warm spare", [sys.executable, "-c", FAKE_SPARE], role="spare",
                         stdin_pipe=True)
        assert _wait(lambda: leg.poll() is not None and READY_TEXT in spare.log_path.read_text())
        old = leg.pid
        assert ch.adopt(leg, spare, encode_handoff(["L5", "30"], leg.log_path.resolve()), note="exit code -9")
        assert leg.pid == spare.pid and leg.pids == [old, spare.pid] and leg.poll() is None
        assert ch.children == [leg] and ch.dead() == []
        assert not spare.log_path.exists()                                   # copied into the leg's log
        assert _wait(lambda: "became L5 30" in leg.log_path.read_text())
        text = leg.log_path.read_text()
        assert text.index("leg output") < text.index(f"---- restarted: exit code -9; the warm spare (pid {leg.pid})") \
            < text.index(f"fake-spare {READY_TEXT}") < text.index("became L5 30")
        # a spare that is gone cannot be adopted: the leg stays as it was, for a fresh restart
        gone = ch.start("spare-2", "the warm spare", [sys.executable, "-c", "pass"], role="spare", stdin_pipe=True)
        assert _wait(lambda: gone.poll() is not None)
        os.kill(leg.pid, signal.SIGKILL)
        assert _wait(lambda: leg.poll() is not None)
        assert not ch.adopt(leg, gone, encode_handoff(["L5", "30"], leg.log_path), note="again")
        assert leg.pid == spare.pid and "is gone; started afresh" in leg.log_path.read_text()
    finally:
        ch.stop_all(sigint_grace=2.0, sigterm_grace=1.0)


# ---------------------------------------------------------------------- fcp-leg --spare itself
@pytest.mark.ros
def test_a_spare_refuses_other_ros_arguments_and_stops_on_sigint_while_it_waits(tmp_path, ros_env):
    root = Path(__file__).resolve().parent.parent
    ros = ["--ros-args", "--params-file", str(root / "config" / "fcp_gait.yaml")]
    argv = [sys.executable, "-u", "-m", "fcp_gait_ros.ros.leg_node", "--spare", *ros]
    ch = Children(tmp_path / "logs", ros_env)
    try:
        a = ch.start("spare-1", "the warm spare", argv, role="spare", stdin_pipe=True)
        assert _wait(lambda: READY_TEXT in a.log_path.read_text() or a.poll() is not None, 60), \
            a.log_path.read_text()
        leg_log = tmp_path / "logs" / "leg_L3.log"
        leg_log.write_text("")
        a.popen.stdin.write(encode_handoff(["L3", *ros, "-p", "gait.kp:=1.0"], leg_log))
        a.popen.stdin.close()
        assert _wait(lambda: a.poll() is not None, 30)
        assert a.poll() == 2
        text = leg_log.read_text()                            # its output went to the leg's log
        assert "fcp-leg: error: warm spare (pid" in text and "are not the spare's" in text, text
        assert "started afresh" in text and "Traceback" not in text
        b = ch.start("spare-2", "the warm spare", argv, role="spare", stdin_pipe=True)
        assert _wait(lambda: READY_TEXT in b.log_path.read_text() or b.poll() is not None, 60)
        os.killpg(b.pid, signal.SIGINT)
        assert _wait(lambda: b.poll() is not None, 10) and b.poll() == 0
        assert "stopping (SIGINT) before a leg was handed over" in b.log_path.read_text()
    finally:
        ch.stop_all(sigint_grace=2.0, sigterm_grace=1.0)
