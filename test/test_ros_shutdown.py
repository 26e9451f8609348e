"""A node's process goes away when it is stopped (fcp_gait_ros/ros/common.py: shutdown,
exit_process), also where its tear-down blocks in C with the GIL held, which no Python
watchdog thread can end.  Each case runs in a child interpreter: no ROS is needed (the
tear-down's executor and context are None, the blocking closer is a libc call)."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from fcp_gait_ros.ros.common import HARD_STOP_EXTRA_S

#: wall seconds a child may take before the test calls it hung
HUNG_S = 30.0


def _child(code: str) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HUNG_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the child process did not end within {HUNG_S:g} s")
    return done, time.monotonic() - t0


def test_a_tear_down_that_blocks_holding_the_gil_still_ends_the_process():
    # ctypes.PyDLL calls keep the GIL: the shutdown watchdog thread cannot run
    done, wall = _child(
        "import ctypes\n"
        "from fcp_gait_ros.ros.common import shutdown\n"
        "print('tearing down', flush=True)\n"
        "shutdown(None, [lambda: ctypes.PyDLL(None).sleep(60)], None, grace_s=1.0)\n"
        "print('returned', flush=True)\n")
    assert done.returncode == -signal.SIGALRM, (done.returncode, done.stderr)
    assert "tearing down" in done.stdout and "returned" not in done.stdout
    assert wall < 1.0 + HARD_STOP_EXTRA_S + 15.0     # grace_s, the alarm, interpreter start-up


def test_a_tear_down_that_returns_leaves_no_alarm_and_keeps_a_sigalrm_handler():
    done, _ = _child(
        "import signal\n"
        "from fcp_gait_ros.ros.common import shutdown\n"
        "shutdown(None, [], None, grace_s=5.0)\n"
        "print('pending after default', signal.getitimer(signal.ITIMER_REAL))\n"
        "handler = lambda *a: None\n"
        "signal.signal(signal.SIGALRM, handler)\n"
        "signal.alarm(50)\n"
        "shutdown(None, [], None, grace_s=5.0)\n"
        "print('own handler kept', signal.getsignal(signal.SIGALRM) is handler)\n"
        "print('own alarm kept', signal.alarm(0) > 40)\n")
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["pending after default (0.0, 0.0)", "own handler kept True", "own alarm kept True"]


def test_exit_process_leaves_with_its_code_and_output_but_without_the_interpreter_teardown():
    done, _ = _child(             # _child fails the test if the teardown ran (60 s)
        "import atexit, sys, time\n"
        "from fcp_gait_ros.ros.common import exit_process\n"
        "atexit.register(time.sleep, 60)          # a teardown that would hang\n"
        "print('buffered, not flushed')\n"
        "sys.stderr.write('also buffered')\n"
        "exit_process(3)\n")
    assert done.returncode == 3
    assert done.stdout == "buffered, not flushed\n" and done.stderr == "also buffered"
