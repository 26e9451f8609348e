"""The leg fork server (ros/forkserver.py, launch/forkserver.py): the processes layout's
legs are forked from one preloaded interpreter, are the launcher's children, show their
own command lines and walk exactly as legs started afresh; a server that cannot serve
is a named error."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import psutil
import pytest
from rosproc import LOCKSTEP_ARGS

pytestmark = pytest.mark.ros


def _client(tmp_path, server_argv: list[str]) -> str:
    """ForkServer(server_argv) in a process of its own (it makes its process a child
    subreaper, which the test process must not become); what it raised, or 'ok'."""
    code = textwrap.dedent(f"""
        import os
        from fcp_gait_ros.launch.forkserver import ForkServer, ForkServerError
        env = dict(os.environ, FCP_PARENT_PID=str(os.getpid()))
        try:
            server = ForkServer({server_argv!r}, env, {str(tmp_path / "fs.log")!r})
            server.ready()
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


def _leg_cmdlines(launcher_pid: int) -> list[list[str]]:
    """The command lines of the launcher's leg processes (children, not the spare)."""
    out = []
    try:
        kids = psutil.Process(launcher_pid).children()
    except psutil.NoSuchProcess:
        return out
    for k in kids:
        try:
            cmd = k.cmdline()
        except psutil.NoSuchProcess:
            continue
        if "fcp_gait_ros.ros.leg_node" in cmd and "--spare" not in cmd:
            out.append(cmd)
    return out


def test_forked_legs_are_the_launchers_children_with_their_command_lines_and_walk_as_direct(procs, tmp_path):
    run = tmp_path / "run"
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", "4", "--run-dir", run,
                                  "--summary", tmp_path / "processes.json", *LOCKSTEP_ARGS,
                                  name="launch", timeout=200)
    launcher.wait_for_output("starting the simulation", timeout=150)
    cmdlines = _leg_cmdlines(launcher.pid)
    assert launcher.wait(150) == 0, launcher.output()
    assert "20 of the leg processes forked by the fork server" in launcher.output(), launcher.output()
    names = sorted(cmd[cmd.index("fcp_gait_ros.ros.leg_node") + 1] for cmd in cmdlines)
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
