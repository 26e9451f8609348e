"""The warm spare's side of the hand-over: what the launcher tells a waiting leg process
(docs/graph.md, "Failure model").

A warm spare is ``fcp-leg --spare [--ros-args ...]``: a leg process that has done the
slow part of a start (interpreter, imports, the rclpy context, its DDS participant,
discovered by the graph) and waits on its stdin for the one line that says which leg it
becomes.  That line is JSON::

    {"argv": ["L5", "--scenario", "RUN/scenario.yaml", "--ros-args", ...], "log": "RUN/logs/leg_L5.log"}

``argv`` is exactly what a fresh ``fcp-leg`` process of that leg would get (the launcher
decides; the spare only checks that the ROS arguments are those its context was
initialised with), ``log`` the leg's log, to which the spare's output is appended from
then on.  The fork server's requests (ros/forkserver.py) are such lines too, with two
more keys: ``"module"``, the node module whose ``main`` the forked process runs (without
it, the leg node's), and ``"stdin": true`` for a process whose stdin is the pipe the
server was started with (a warm spare's; else /dev/null).  Importing this module does not
import rclpy (the launcher uses it).
"""
from __future__ import annotations

import json
import os
import select
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Handoff", "HandoffError", "encode_handoff", "decode_handoff", "LineReader", "MAX_LINE_BYTES",
           "READY_TEXT", "FORKSERVER_READY_TEXT"]

#: What a spare's log says once it waits (after it, it writes nothing before the hand-over).
READY_TEXT = "ready: waiting on stdin for the leg it becomes"
#: The fork server's first line on stdout once it takes requests (ros/forkserver.py,
#: whose requests are hand-over lines too; here so that the launcher reads it without rclpy).
FORKSERVER_READY_TEXT = "fork server ready"

#: A hand-over line longer than this is refused (an argv with a few parameter files is
#: far below it; a spare must not buffer whatever a broken writer sends).
MAX_LINE_BYTES = 1 << 20


class HandoffError(ValueError):
    """A hand-over line the spare cannot use (says why)."""


@dataclass(frozen=True)
class Handoff:
    argv: tuple[str, ...]       # the leg process's arguments (without the interpreter and module)
    log: Path                   # the leg's log: the spare's output goes there from now on
    module: str | None = None   # the fork server's requests: the node module to run (None: the leg's)
    stdin: bool = False         # the fork server's requests: stdin is the server's pipe (a spare's)


def encode_handoff(argv: list[str], log: Path | str, module: str | None = None, stdin: bool = False) -> bytes:
    """The one line the launcher writes to a spare's stdin (``module``, ``stdin``: to the
    fork server)."""
    info = {"argv": [str(a) for a in argv], "log": str(log)}
    if module is not None:
        info["module"] = module
    if stdin:
        info["stdin"] = True
    return (json.dumps(info) + "\n").encode()


def decode_handoff(line: bytes | str) -> Handoff:
    """The hand-over of one line (see the module docstring); HandoffError if it is not one."""
    text = line.decode(errors="replace") if isinstance(line, bytes) else line
    try:
        info = json.loads(text)
    except ValueError as exc:
        raise HandoffError(f"hand-over line is not JSON ({exc}): {text[:80]!r}") from None
    if not isinstance(info, dict):
        raise HandoffError(f"hand-over line is not a JSON object: {text[:80]!r}")
    argv, log = info.get("argv"), info.get("log")
    if not isinstance(argv, list) or not argv or not all(isinstance(a, str) for a in argv):
        raise HandoffError("hand-over line: 'argv' must be a non-empty list of strings (the leg's arguments)")
    if not isinstance(log, str) or not log:
        raise HandoffError("hand-over line: 'log' must be the path of the leg's log")
    module = info.get("module")
    if module is not None and (not isinstance(module, str) or not module):
        raise HandoffError("hand-over line: 'module', if given, must be the name of a node module")
    stdin = info.get("stdin", False)
    if not isinstance(stdin, bool):
        raise HandoffError("hand-over line: 'stdin', if given, must be true or false")
    return Handoff(tuple(argv), Path(log), module, stdin)


class LineReader:
    """Reads one line from a file descriptor without blocking a stop flag out: ``read``
    waits at most ``period_s`` per look (select), so SIGINT/SIGTERM (which only set the
    flag) end the wait.  None: the flag was set, or the writer closed the pipe first."""

    def __init__(self, fd: int, period_s: float = 0.2):
        self.fd, self.period_s = fd, period_s
        self._buf = b""

    def read(self, stopped: Callable[[], bool]) -> bytes | None:
        while b"\n" not in self._buf:
            if stopped():
                return None
            ready, _, _ = select.select([self.fd], [], [], self.period_s)
            if not ready:
                continue
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None                            # EOF before a whole line
            self._buf += chunk
            if len(self._buf) > MAX_LINE_BYTES:
                raise HandoffError(f"hand-over line longer than {MAX_LINE_BYTES} bytes")
        line, _, self._buf = self._buf.partition(b"\n")
        return line
