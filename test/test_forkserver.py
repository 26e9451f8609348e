"""The fork server (ros/forkserver.py, launch/forkserver.py): the processes layout's
simulator, legs, operator and first warm spare are forked from one preloaded
interpreter, are the launcher's children, show their own command lines and walk exactly
as processes started afresh; a forked node imports nothing of its own before it runs; a
server that cannot serve, or a request it cannot serve, is a named error."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import psutil
import pytest
from rosproc import LOCKSTEP_ARGS

pytestmark = pytest.mark.ros


def _client(tmp_path, server_argv: list[str], request: str = "") -> str:
    """ForkServer(server_argv) in a process of its own (it makes its process a child
    subreaper, which the test process must not become), then ``request`` (code that uses
    ``server``); what it raised, or 'ok'."""
    code = textwrap.dedent(f"""
        import os
        from fcp_gait_ros.launch.forkserver import ForkServer, ForkServerError
        env = dict(os.environ, FCP_PARENT_PID=str(os.getpid()))
        try:
            server = ForkServer({server_argv!r}, env, {str(tmp_path / "fs.log")!r})
            server.ready()
            {request}
            server.close()
            print("ok")
        except ForkServerError as exc:
            print("ForkServerError:", exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_server_that_is_not_one_is_a_named_error(tmp_path):
    said = _client(tmp_path, [sys.executable, "-c", "print('hello')"])
    assert said.startswith("ForkServerError: the fork server said b'hello' instead of being ready"), said
    gone = _client(tmp_path, [sys.executable, "-c", "import sys; sys.exit(4)"])
    assert gone.startswith("ForkServerError: the fork server exited with code 4"), gone
    assert _client(tmp_path, [sys.executable, "-u", "-m", "fcp_gait_ros.ros.forkserver"]) == "ok"


def test_a_request_the_server_cannot_serve_is_a_named_error(tmp_path):
    server = [sys.executable, "-u", "-m", "fcp_gait_ros.ros.forkserver"]
    other = _client(tmp_path, server, "server.fork('os', ['x'], 'x.log')")
    assert other.startswith("ForkServerError: the fork server did not fork: this fork server does not serve os "
                            "(only fcp_gait_ros.ros.leg_node, fcp_gait_ros.ros.operator_node, "
                            "fcp_gait_ros.ros.sim_node)"), other
    piped = _client(tmp_path, server, "server.fork('fcp_gait_ros.ros.leg_node', ['--spare'], 'x.log', stdin=True)")
    assert piped.startswith("ForkServerError: the fork server has no stdin pipe to give"), piped


PREPARED_START = """
import json, sys
from fcp_gait_ros.ros import leg_node, operator_node
from fcp_gait_ros.ros.common import init_context
leg_node.prepare()
operator_node.prepare()
before = set(sys.modules)
context = init_context(["test"])
nodes = [leg_node.LegNode("L1", context=context), leg_node.LegNode("R10", context=context),
         operator_node.OperatorNode(context=context)]
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def test_a_prepared_node_start_imports_nothing_of_its_own(ros_env):
    """What the fork server does before it forks (each module's prepare) leaves no module
    for a forked leg or operator to import (each did some 130 without it: their own
    memory, in every process)."""
    out = subprocess.run([sys.executable, "-c", PREPARED_START], capture_output=True, text=True, timeout=120,
                         env=ros_env)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def _child_cmdlines(launcher_pid: int) -> list[list[str]]:
    """The command lines of the launcher's child processes."""
    out = []
    try:
        kids = psutil.Process(launcher_pid).children()
    except psutil.NoSuchProcess:
        return out
    for k in kids:
        try:
            out.append(k.cmdline())
        except psutil.NoSuchProcess:
            continue
    return out


def _child_maps(launcher_pid: int) -> list[tuple[list[str], str]]:
    """(command line, /proc/PID/maps) of each of the launcher's children."""
    out = []
    for k in psutil.Process(launcher_pid).children():
        try:
            out.append((k.cmdline(), Path(f"/proc/{k.pid}/maps").read_text()))
        except (psutil.NoSuchProcess, OSError):
            continue
    return out


def test_forked_nodes_are_the_launchers_children_with_their_command_lines_and_walk_as_direct(procs, tmp_path):
    run = tmp_path / "run"
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", "4", "--run-dir", run,
                                  "--summary", tmp_path / "processes.json", *LOCKSTEP_ARGS,
                                  name="launch", timeout=200)
    launcher.wait_for_output("starting the simulation", timeout=150)
    cmdlines = _child_cmdlines(launcher.pid)
    # the simulator imports its own modules after its fork: no leg inherits pybullet
    with_pybullet = [cmd[cmd.index("-m") + 1] for cmd, maps in _child_maps(launcher.pid)
                     if "pybullet" in maps and "-m" in cmd]
    assert launcher.wait(150) == 0, launcher.output()
    assert with_pybullet == ["fcp_gait_ros.ros.sim_node"], with_pybullet
    assert ("the simulator, 20 of the leg processes, the operator and the warm spare forked by the fork server"
            in launcher.output()), launcher.output()
    modules = sorted(cmd[cmd.index("-m") + 1] for cmd in cmdlines if "-m" in cmd)
    assert modules == sorted(["fcp_gait_ros.ros.sim_node", "fcp_gait_ros.ros.operator_node",
                              *["fcp_gait_ros.ros.leg_node"] * 21]), cmdlines       # 20 legs and the spare
    legs = [cmd for cmd in cmdlines if "fcp_gait_ros.ros.leg_node" in cmd and "--spare" not in cmd]
    names = sorted(cmd[cmd.index("fcp_gait_ros.ros.leg_node") + 1] for cmd in legs)
    assert names == sorted(f"{s}{i}" for i in range(1, 11) for s in "LR"), names
    for leg in ("L1", "R10"):
        log = (run / "logs" / f"leg_{leg}.log").read_text()
        assert f"-m fcp_gait_ros.ros.leg_node {leg} --ros-args" in log.splitlines()[0], log[:300]
        assert f"up: segment {int(leg[1:])}, side {leg[0]}" in log, log[:600]
    direct = procs.start_module("fcp_gait_ros.launch.cli", "--layout", "direct", "--duration", "4", "--quiet",
                                "--run-dir", tmp_path / "direct", "--summary", tmp_path / "direct.json",
                                name="direct", timeout=120)
    assert direct.wait(110) == 0, direct.output()
    forked_sha = json.loads((tmp_path / "processes.json").read_text())["trajectory_sha256"]
    assert forked_sha == json.loads((tmp_path / "direct.json").read_text())["trajectory_sha256"]


def test_no_forkserver_starts_every_leg_with_its_own_interpreter(procs, tmp_path):
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", "0.5", "--run-dir", tmp_path / "run",
                                  "--no-forkserver", "--no-spare", name="launch", timeout=200)
    assert launcher.wait(180) == 0, launcher.output()
    assert "forked by the fork server" not in launcher.output()
    assert not (tmp_path / "run" / "logs" / "forkserver.log").exists()
