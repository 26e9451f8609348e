"""The launcher's fork server: node processes forked from one interpreter that has
already imported what they need (docs/graph.md, "Processes and memory").

``python -u -m fcp_gait_ros.ros.forkserver [--stdin-fd FD]`` imports the modules of the
leg node and the operator (:data:`PRELOADED`: rclpy, the message packages, numpy,
pydantic, the project), does what their start does without an rclpy context (each
module's ``prepare``: ros/common.py prepare_start), moves every object that made into
the garbage collector's permanent generation (``gc.freeze``: a collection in a child
would otherwise write to every object's header and copy the page), prints
``FORKSERVER_READY_TEXT`` (ros/spare.py) on stdout and then reads requests on stdin, one
line each, in the warm spare's format (ros/spare.py) with the node's module:
``{"argv": [the process's arguments], "log": "RUN/logs/leg_L5.log", "module":
"fcp_gait_ros.ros.leg_node"}``.

For each it forks twice: the intermediate process forks the node process and exits at
once, so the kernel hands the node process to the nearest child subreaper, the launcher
(launch/forkserver.py sets PR_SET_CHILD_SUBREAPER): the launcher then waits for its exit
code as for any child.  The node process makes its own session (its process group is
what the launcher signals), sends its output to the log, waits until its parent is the
launcher (``FCP_PARENT_PID``; ros/common.py die_with_parent asks for that) and runs
exactly what ``python -m MODULE ARGV`` runs, under that command line (setproctitle:
``ps`` and ``pgrep -f leg_node`` see it as such a process).  No rclpy context, thread or
DDS participant exists before the fork: each node process makes its own.  The server
answers each request with one line, ``{"pid": N}`` or ``{"error": "why"}``, and exits
when its stdin closes (the launcher closes it once the nodes are started) or on
SIGINT/SIGTERM.  It also forks the simulator (:data:`SERVED`), which imports its own
modules after the fork.  A request with ``"stdin": true`` (a warm spare's) gets the pipe
``--stdin-fd`` as its stdin, once; every other forked process closes that pipe.

Measured (processes layout, N = 10, 2-core AMD EPYC), PSS of one process: a leg 20.7 MB
forked so, 29 MB forked without the ``prepare`` step, 45 MB started with its own
interpreter; the layout's peak PSS 582 MB against 1111 MB; a 0.5 s run takes 7.2 s of
wall time and 7.6 s of CPU against 12.6 s and 18.4 s with every process started afresh
(medians of 5 alternated pairs).
"""
from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import signal
import sys
import time

import setproctitle

from fcp_gait_ros.ros import leg_node, operator_node
from fcp_gait_ros.ros.common import die_with_parent, exit_process, fail
from fcp_gait_ros.ros.spare import FORKSERVER_READY_TEXT, HandoffError, decode_handoff

__all__ = ["main", "PRELOADED", "SERVED", "REPARENT_TIMEOUT_S"]

PROG = "fcp-forkserver"
#: The node modules the server has imported and prepared (each has ``prepare`` and ``main``).
PRELOADED = (leg_node, operator_node)
#: The node modules the server forks processes of: the preloaded ones, and the simulator,
#: which imports its own modules after the fork (pybullet and the simulation are no
#: leg's to inherit: imported ahead, they made every forked leg's own memory 1 MB larger).
SERVED = (*(m.__name__ for m in PRELOADED), "fcp_gait_ros.ros.sim_node")
#: A request without a module: the leg node's.
DEFAULT_MODULE = leg_node.__name__
#: A forked process waits at most this long [s] to be handed to the launcher before it gives up.
REPARENT_TIMEOUT_S = 10.0
#: Exit code of a forked process that was not handed to the launcher in time.
EXIT_NOT_REPARENTED = 3


def _become(module: str, argv: list[str], log: str, launcher: int, stdin_fd: int | None, use_stdin: bool) -> None:
    """In the forked node process: own session, output to ``log``, stdin the server's pipe
    ``stdin_fd`` if ``use_stdin`` else /dev/null (the pipe closed), wait for the launcher
    to be the parent, then the node module ``module``'s main; never returns."""
    try:
        os.setsid()
        fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        source = stdin_fd if use_stdin else os.open(os.devnull, os.O_RDONLY)
        os.dup2(source, 0)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.close(source)
        if stdin_fd is not None and not use_stdin:
            os.close(stdin_fd)             # the spare's pipe is the spare's alone
        end = time.monotonic() + REPARENT_TIMEOUT_S
        while os.getppid() != launcher:
            if time.monotonic() > end:
                fail(PROG, f"forked process (pid {os.getpid()}) was not handed to the launcher (pid {launcher}) "
                           f"within {REPARENT_TIMEOUT_S:g} s: is it a child subreaper?")
                exit_process(EXIT_NOT_REPARENTED)
            time.sleep(0.001)
        # ps, pgrep -f and psutil show the command line a fresh start of this node has
        setproctitle.setproctitle(" ".join([sys.executable, "-u", "-m", module, *argv]))
        code = importlib.import_module(module).main(argv)
    except BaseException as exc:           # nothing may return into the server's loop
        print(f"{PROG}: error: forked {module}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        code = 1
    exit_process(code)


def _fork(module: str, argv: list[str], log: str, launcher: int, stdin_fd: int | None = None,
          use_stdin: bool = False) -> int:
    """Fork a node process of ``module`` (module docstring); its pid once it is the
    launcher's child."""
    read_end, write_end = os.pipe()
    middle = os.fork()
    if middle == 0:
        os.close(read_end)
        try:
            node = os.fork()
        except OSError:
            os._exit(1)
        if node == 0:
            os.close(write_end)
            _become(module, argv, log, launcher, stdin_fd, use_stdin)
        os.write(write_end, str(node).encode())
        os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as f:
        text = f.read().decode()
    _, status = os.waitpid(middle, 0)
    if not text or os.waitstatus_to_exitcode(status) != 0:
        raise OSError("fork failed in the intermediate process")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description="The launcher's fork server (fcp-launch starts it).")
    parser.add_argument("--stdin-fd", type=int, default=None, metavar="FD",
                        help="a pipe's read end: the stdin of the one process asked for with \"stdin\": true")
    args = parser.parse_args(argv)
    stdin_fd = args.stdin_fd
    die_with_parent()
    parent = os.environ.get("FCP_PARENT_PID")
    if not parent:
        return fail(PROG, "FCP_PARENT_PID is not set: the fork server is started by fcp-launch")
    launcher = int(parent)
    for sig in (signal.SIGINT, signal.SIGTERM):      # end quietly; a forked leg installs its own
        signal.signal(sig, signal.SIG_DFL)
    for module in PRELOADED:
        module.prepare()
    gc.collect()
    gc.freeze()
    print(FORKSERVER_READY_TEXT, flush=True)
    for line in sys.stdin.buffer:
        try:
            handoff = decode_handoff(line)
            module = handoff.module or DEFAULT_MODULE
            if module not in SERVED:
                raise HandoffError(f"this fork server does not serve {handoff.module} (only {', '.join(SERVED)})")
            if handoff.stdin and stdin_fd is None:
                raise HandoffError("no stdin pipe to give: none was given (--stdin-fd) or it was given already")
            reply = {"pid": _fork(module, list(handoff.argv), str(handoff.log), launcher, stdin_fd, handoff.stdin)}
            if handoff.stdin:
                os.close(stdin_fd)
                stdin_fd = None
        except (HandoffError, OSError) as exc:
            reply = {"error": str(exc)}
        print(json.dumps(reply), flush=True)
    return 0


if __name__ == "__main__":
    exit_process(main())
