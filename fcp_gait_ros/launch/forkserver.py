"""The launcher's side of the fork server (ros/forkserver.py; docs/graph.md, "Processes
and memory").

In the processes and ``groups:K`` layouts the launcher starts the simulator, the leg
processes, the operator and the first warm spare through one fork server instead of one
interpreter each: :class:`ForkServer` starts it, makes the launcher a child subreaper
(Linux PR_SET_CHILD_SUBREAPER: a forked process whose intermediate parent exits becomes
the launcher's child, so the launcher waits for its exit code as for any other), asks it
for one process per request and closes it once the nodes are started.  The spare's stdin
is a pipe made before the server starts (its read end is the server's ``--stdin-fd``,
its write end the forked spare's ``stdin`` here).  :class:`ForkedProcess` is the part of
``subprocess.Popen`` that :class:`~fcp_gait_ros.launch.supervisor.Child` uses, for such
a process.

What stays as before: every node is its own OS process with its own process group, log,
rclpy context and DDS participant, stopped by the launcher by process group; a leg that
dies is restarted by the warm spare or afresh with its own interpreter
(launch/spare.py).  If the server cannot be started or fails a request, the launcher
says so in one line and starts the remaining nodes with their own interpreters
(``--no-forkserver`` always does).
"""
from __future__ import annotations

import ctypes
import json
import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from fcp_gait_ros.ros.spare import FORKSERVER_READY_TEXT, HandoffError, LineReader, encode_handoff

__all__ = ["ForkServer", "ForkServerError", "ForkedProcess", "FORKSERVER_MODULE", "become_subreaper",
           "READY_TIMEOUT_S", "REPLY_TIMEOUT_S"]

FORKSERVER_MODULE = "fcp_gait_ros.ros.forkserver"
#: Wall seconds for the server to import the leg's modules and say it is ready (measured
#: about 2 s on 2 busy cores).
READY_TIMEOUT_S = 60.0
#: Wall seconds for the answer to one request (two forks).
REPLY_TIMEOUT_S = 10.0
_PR_SET_CHILD_SUBREAPER = 36


class ForkServerError(RuntimeError):
    """The fork server could not be started or did not fork a process (says why)."""


def become_subreaper() -> bool:
    """Make this process a child subreaper (orphaned descendants become its children);
    False where the kernel refuses."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):    # pragma: no cover - not Linux
        return False


class ForkedProcess:
    """``pid``, ``poll``, ``wait``, ``returncode`` and ``stdin`` (None) of a process
    that the fork server forked and the kernel made this process's child."""

    def __init__(self, pid: int, stdin=None):
        self.pid = pid
        self.stdin = stdin                 # a warm spare's: the write end of its stdin pipe
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:
                # not (or no longer) ours to wait for: gone without an exit code we can read
                self.returncode = -1 if not Path(f"/proc/{self.pid}").exists() else None
                return self.returncode
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(str(self.pid), timeout)
            time.sleep(0.01)
        return self.returncode


class ForkServer:
    """One fork server process (module docstring), started at once; it takes requests
    once it has imported (:meth:`ready`).  ``argv``: its command line; ``env``: its
    environment (the children's: FCP_PARENT_PID included); ``log``: where its own
    output goes; ``stdin_pipe``: the server gets the read end of a pipe (``--stdin-fd``)
    to be the stdin of one process it forks (a warm spare: ``fork(..., stdin=True)``)."""

    def __init__(self, argv: Sequence[str], env: dict[str, str], log: Path, stdin_pipe: bool = False):
        if not become_subreaper():
            raise ForkServerError("this process cannot be a child subreaper (PR_SET_CHILD_SUBREAPER)")
        self.log = Path(log)
        self.log.parent.mkdir(parents=True, exist_ok=True)
        self._log_file = open(self.log, "wb")
        argv = [str(a) for a in argv]
        self._stdin_w = None
        read_end = None
        if stdin_pipe:
            read_end, self._stdin_w = os.pipe()
            argv += ["--stdin-fd", str(read_end)]
        try:
            self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log_file,
                                         env=env, start_new_session=True,
                                         pass_fds=(read_end,) if read_end is not None else ())
        except BaseException:
            self._close_stdin_pipe()
            self._log_file.close()
            raise
        finally:
            if read_end is not None:
                os.close(read_end)
        self._reader = LineReader(self.proc.stdout.fileno(), period_s=0.05)
        self._ready = False

    def ready(self) -> None:
        """Wait until the server has imported what a leg needs (ForkServerError if it does
        not say so in READY_TIMEOUT_S); :meth:`fork` calls it."""
        if self._ready:
            return
        line = self._line(READY_TIMEOUT_S, "to be ready")
        if line.strip() != FORKSERVER_READY_TEXT.encode():
            self.close()
            raise ForkServerError(f"the fork server said {line[:80]!r} instead of being ready (log {self.log})")
        self._ready = True

    def _line(self, timeout: float, what: str) -> bytes:
        end = time.monotonic() + timeout
        try:
            line = self._reader.read(lambda: time.monotonic() > end)
        except HandoffError as exc:                  # a line longer than any answer
            self.close()
            raise ForkServerError(f"the fork server's output: {exc} (log {self.log})") from None
        if line is not None:
            return line
        try:                                         # before the deadline: its stdout closed
            code = self.proc.wait(5.0) if time.monotonic() <= end else self.proc.poll()
        except subprocess.TimeoutExpired:
            code = None
        self.close()
        if code is not None:
            raise ForkServerError(f"the fork server exited with code {code} (log {self.log})")
        raise ForkServerError(f"no answer from the fork server within {timeout:g} s {what} (log {self.log})")

    def fork(self, module: str, args: Sequence[str], log: Path, stdin: bool = False) -> ForkedProcess:
        """A process of the node module ``module`` (one the server serves: ros/forkserver.py
        SERVED) and the arguments ``args`` (those after ``-m MODULE``), its output appended
        to ``log``; ``stdin``: its stdin is the server's pipe, whose write end is the
        process's ``stdin`` (once: ForkServerError without a pipe or the second time)."""
        self.ready()
        if stdin and self._stdin_w is None:
            raise ForkServerError("the fork server has no stdin pipe to give (not asked for, or given already)")
        try:
            self.proc.stdin.write(encode_handoff([str(a) for a in args], Path(log).resolve(), module, stdin))
            self.proc.stdin.flush()
        except OSError as exc:
            self.close()
            raise ForkServerError(f"the fork server is gone ({exc}; log {self.log})") from None
        line = self._line(REPLY_TIMEOUT_S, "to a request")
        try:
            reply = json.loads(line)
        except ValueError:
            reply = None
        if isinstance(reply, dict) and isinstance(reply.get("pid"), int):
            if not stdin:
                return ForkedProcess(reply["pid"])
            write_end, self._stdin_w = self._stdin_w, None
            return ForkedProcess(reply["pid"], stdin=os.fdopen(write_end, "wb"))
        self.close()
        why = reply.get("error") if isinstance(reply, dict) else None
        raise ForkServerError(f"the fork server did not fork: {why or repr(line[:80])} (log {self.log})")

    def _close_stdin_pipe(self) -> None:
        if self._stdin_w is not None:
            os.close(self._stdin_w)
            self._stdin_w = None

    def close(self) -> None:
        """Close its stdin (it exits) and wait for it; SIGKILL after 5 s; the write end of
        a stdin pipe not given is closed."""
        self._close_stdin_pipe()
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self._log_file.close()
