"""The launcher's fork server: leg processes forked from one interpreter that has
already imported what a leg needs (docs/graph.md, "Processes and memory").

``python -u -m fcp_gait_ros.ros.forkserver`` imports the leg node's modules (rclpy, the
message packages, numpy, pydantic, the project), moves every object they made into the
garbage collector's permanent generation (``gc.freeze``: a collection in a child would
otherwise write to every object's header and copy the page), prints
``FORKSERVER_READY_TEXT`` (ros/spare.py) on stdout and then reads requests on stdin, one
line each, in the warm spare's format (ros/spare.py):
``{"argv": [the leg process's arguments], "log": "RUN/logs/leg_L5.log"}``.

For each it forks twice: the intermediate process forks the leg process and exits at
once, so the kernel hands the leg process to the nearest child subreaper, the launcher
(launch/forkserver.py sets PR_SET_CHILD_SUBREAPER): the launcher then waits for its exit
code as for any child.  The leg process makes its own session (its process group is
what the launcher signals), sends its output to the log, waits until its parent is the
launcher (``FCP_PARENT_PID``; ros/common.py die_with_parent asks for that) and runs
exactly what ``python -m fcp_gait_ros.ros.leg_node ARGV`` runs, under that command line
(setproctitle: ``ps`` and ``pgrep -f leg_node`` see it as such a process).  No rclpy context,
thread or DDS participant exists before the fork: each leg makes its own.  The server
answers each request with one line, ``{"pid": N}`` or ``{"error": "why"}``, and exits when
its stdin closes (the launcher closes it once the legs are started) or on SIGINT/SIGTERM.

Measured (processes layout, N = 10, 2-core AMD EPYC): a leg process forked so has a PSS
of 29 MB against 45 MB for one started with its own interpreter, and a 0.5 s run takes
12.2 s of wall time against 17.8 s (median of 5 alternated pairs).
"""
from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time

import setproctitle

from fcp_gait_ros.ros import leg_node
from fcp_gait_ros.ros.common import die_with_parent, exit_process, fail
from fcp_gait_ros.ros.spare import FORKSERVER_READY_TEXT, HandoffError, decode_handoff

__all__ = ["main", "REPARENT_TIMEOUT_S"]

PROG = "fcp-leg-forkserver"
#: A forked leg waits at most this long [s] to be handed to the launcher before it gives up.
REPARENT_TIMEOUT_S = 10.0
#: Exit code of a forked leg that was not handed to the launcher in time.
EXIT_NOT_REPARENTED = 3


def _become_leg(argv: list[str], log: str, launcher: int) -> None:
    """In the forked leg process: own session, output to ``log``, wait for the launcher
    to be the parent, then the leg node's main; never returns."""
    try:
        os.setsid()
        fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.close(null)
        end = time.monotonic() + REPARENT_TIMEOUT_S
        while os.getppid() != launcher:
            if time.monotonic() > end:
                fail(PROG, f"forked leg (pid {os.getpid()}) was not handed to the launcher (pid {launcher}) "
                           f"within {REPARENT_TIMEOUT_S:g} s: is it a child subreaper?")
                exit_process(EXIT_NOT_REPARENTED)
            time.sleep(0.001)
        # ps, pgrep -f and psutil show the command line a fresh start of this leg has
        setproctitle.setproctitle(" ".join([sys.executable, "-u", "-m", leg_node.__name__, *argv]))
        code = leg_node.main(argv)
    except BaseException as exc:           # nothing may return into the server's loop
        print(f"{PROG}: error: forked leg: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        code = 1
    exit_process(code)


def _fork_leg(argv: list[str], log: str, launcher: int) -> int:
    """Fork a leg process (module docstring); its pid once it is the launcher's child."""
    read_end, write_end = os.pipe()
    middle = os.fork()
    if middle == 0:
        os.close(read_end)
        try:
            leg = os.fork()
        except OSError:
            os._exit(1)
        if leg == 0:
            os.close(write_end)
            _become_leg(argv, log, launcher)
        os.write(write_end, str(leg).encode())
        os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as f:
        text = f.read().decode()
    _, status = os.waitpid(middle, 0)
    if not text or os.waitstatus_to_exitcode(status) != 0:
        raise OSError("fork failed in the intermediate process")
    return int(text)


def main() -> int:
    die_with_parent()
    parent = os.environ.get("FCP_PARENT_PID")
    if not parent:
        return fail(PROG, "FCP_PARENT_PID is not set: the fork server is started by fcp-launch")
    launcher = int(parent)
    for sig in (signal.SIGINT, signal.SIGTERM):      # end quietly; a forked leg installs its own
        signal.signal(sig, signal.SIG_DFL)
    gc.collect()
    gc.freeze()
    print(FORKSERVER_READY_TEXT, flush=True)
    for line in sys.stdin.buffer:
        try:
            handoff = decode_handoff(line)
            reply = {"pid": _fork_leg(list(handoff.argv), str(handoff.log), launcher)}
        except (HandoffError, OSError) as exc:
            reply = {"error": str(exc)}
        print(json.dumps(reply), flush=True)
    return 0


if __name__ == "__main__":
    exit_process(main())
