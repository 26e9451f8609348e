"""fcp-launch when things go wrong: a leg node killed mid-run with --no-respawn, Ctrl-C,
the launcher itself killed.  Every time every child must be gone afterwards (no orphans);
the launcher names a dead node with its exit code and its last log lines.  (Killed nodes
that are restarted: test_faults_ros.py.)"""
from __future__ import annotations

import json
import os
import signal
import sys
import time

import psutil
import pytest

from fcp_gait_ros.launch.faults import transport_env

pytestmark = pytest.mark.ros


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(procs_list) -> list[str]:
    out = []
    for p in procs_list:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(f"{p.pid} {' '.join(p.cmdline())}")
        except psutil.NoSuchProcess:
            pass
    return out


def _wait_gone(procs_list, timeout: float) -> list[str]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = _alive(procs_list)
        if not left:
            return []
        time.sleep(0.1)
    return _alive(procs_list)


def _start_running(procs, tmp_path, *extra):
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", "60", "--run-dir", tmp_path / "run",
                                  *extra, name="launch", timeout=170)
    launcher.wait_for_output("starting the simulation", timeout=120)
    time.sleep(1.0)
    kids = _descendants(launcher.pid)
    assert len(kids) >= 22, [k.cmdline() for k in kids]
    return launcher, kids


def _leg(kids, name: str) -> psutil.Process:
    for k in kids:
        cmd = k.cmdline()
        if "fcp_gait_ros.ros.leg_node" in cmd and name in cmd:
            return k
    raise AssertionError(f"no process of {name}")


def test_killed_leg_node_stops_the_run_without_respawn(procs, tmp_path):
    launcher, kids = _start_running(procs, tmp_path, "--no-respawn")
    victim = _leg(kids, "L3")
    victim.send_signal(signal.SIGKILL)
    rc = launcher.wait(60)
    out = launcher.output()
    assert rc == 1, out
    assert "not restarting /fcp/leg_L3: --no-respawn" in out
    assert "node /fcp/leg_L3 (leg_L3, pid" in out and "exit code -9 (killed by SIGKILL)" in out, out
    assert "up: segment 3, side L" in out          # its last log lines
    assert "stopping the run" in out
    assert _wait_gone(kids, 10) == []


def test_ctrl_c_stops_every_child(procs, tmp_path):
    launcher, kids = _start_running(procs, tmp_path)
    os.kill(launcher.pid, signal.SIGINT)
    rc = launcher.wait(60)
    out = launcher.output()
    assert rc == 130, out
    assert "stopping (SIGINT)" in out
    assert "ignored the previous signal" not in out   # every node stops on SIGINT
    assert _wait_gone(kids, 10) == []
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["ticks"] > 0


def test_children_die_with_the_launcher(procs, tmp_path):
    launcher, kids = _start_running(procs, tmp_path)
    os.kill(launcher.pid, signal.SIGKILL)           # no chance to clean up: PR_SET_PDEATHSIG does it
    launcher.wait(10)
    assert _wait_gone(kids, 15) == []


_SQUATTER = """
import time, rclpy
rclpy.init()
node = rclpy.create_node("leg_L1", namespace="/fcp")
print("squatting", flush=True)
while True:
    time.sleep(0.1)
"""


def test_a_run_refuses_a_domain_that_another_run_is_on_and_starts_nothing(procs, tmp_path):
    """A node of another run (/fcp/leg_L1, on a run's transport) on the domain: exit 1
    naming it, no node started; --shared-domain starts anyway (so the refusal is that check, not a failure)."""
    script = tmp_path / "squatter.py"
    script.write_text(_SQUATTER)
    # on the transport another launcher's run has (its UDP profile, launch/faults.py)
    other_run = transport_env(tmp_path / "other", network=False, environ={})
    squatter = procs.start([sys.executable, "-u", str(script)], name="squatter", timeout=120, env=other_run)
    squatter.wait_for_output("squatting", timeout=60)
    run = tmp_path / "run"
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", "0.5", "--run-dir", run,
                                  name="launch", timeout=120)
    rc = launcher.wait(100)
    out = launcher.output()
    assert rc == 1, out
    assert "already has nodes of another fcp run (/fcp/leg_L1)" in out, out
    assert "--domain-id" in out and "--shared-domain" in out, out
    started = sorted(p.name for p in (run / "logs").glob("*.log") if p.name != "forkserver.log")
    assert started == [], started                    # no node's log: nothing was started
    assert not (run / "summary.json").exists()

    shared = procs.start_module("fcp_gait_ros.launch.cli", "--layout", "single-process", "--duration", "0.5",
                                "--run-dir", tmp_path / "shared", "--shared-domain", "--quiet",
                                name="shared", timeout=120)
    assert shared.wait(100) == 0, shared.output()
    assert json.loads((tmp_path / "shared" / "summary.json").read_text())["ticks"] == 50
