"""Subprocesses for ROS tests: an isolated ROS environment, start with a deadline, stop by PID.

Used through the fixtures of ``test/conftest.py`` (``ros_env``, ``procs``); importable on
its own (it needs neither rclpy nor pytest).

* :func:`session_domain_id` picks one ``ROS_DOMAIN_ID`` in 1..100 for the whole test
  session, unique among the test sessions running on this machine at the same time (a
  lock file per domain id, held until the session ends), and :func:`isolate_environment`
  exports it with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` into ``os.environ``, so
  the test process and every subprocess it starts talk only to each other.
* :class:`ProcessManager` starts Python scripts in their own process group with their
  stdout and stderr in a log file and a wall-clock deadline, stops them by PID
  (SIGINT, then SIGTERM, then SIGKILL, to the whole group) and keeps every process it
  ever started in :data:`STARTED`, so the end of the session can check for leftovers.
"""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO

#: fcp-launch arguments for runs whose tests need every tick in lockstep (deadline_misses
#: 0: bit-identical layouts, bags that resim EQUAL).  The 1 s wall-clock deadlines of
#: config/fcp_gait.yaml once expired at tick 1 of a CI run on 2 cores (23 processes and a
#: recorder starting at once: leg_L6 answered after more than 1 s), which made the
#: trajectory depend on the machine; what a missed deadline does is tested on its own in
#: test_ros_sim_node.py and test_ros_leg_node.py.
LOCKSTEP_ARGS = ("--param", "sim.command_deadline_s:=10.0", "--param", "sim.neighbour_deadline_s:=10.0")


__all__ = ["session_domain_id", "isolate_environment", "RosProcess", "ProcessManager",
           "STARTED", "leftovers", "kill_leftovers", "DOMAIN_ID_RANGE"]

DOMAIN_ID_RANGE = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "fcp_gait_ros-test-domains"

_domain_lock: IO[str] | None = None
_domain_id: int | None = None


def session_domain_id() -> int:
    """A ROS domain id in 1..100 that no other running test session holds.

    Starts at a value derived from the PID and takes the first free id, holding an
    exclusive lock on ``<tmp>/fcp_gait_ros-test-domains/<id>.lock`` until this process
    exits.  ``FCP_TEST_ROS_DOMAIN_ID`` forces a value.
    """
    global _domain_lock, _domain_id
    if _domain_id is not None:
        return _domain_id
    forced = os.environ.get("FCP_TEST_ROS_DOMAIN_ID")
    if forced:
        _domain_id = int(forced)
        return _domain_id
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    n = len(DOMAIN_ID_RANGE)
    start = os.getpid() % n
    for k in range(n):
        candidate = DOMAIN_ID_RANGE[(start + k) % n]
        f = open(LOCK_DIR / f"{candidate}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        f.write(f"{os.getpid()}\n")
        f.flush()
        _domain_lock, _domain_id = f, candidate
        return candidate
    raise RuntimeError(f"all ROS domain ids {DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1} "
                       f"are held by other test sessions ({LOCK_DIR})")


def isolate_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """Put this session's ROS isolation into ``environ`` (default: ``os.environ``)."""
    env = os.environ if environ is None else environ
    env["ROS_DOMAIN_ID"] = str(session_domain_id())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # Deprecated in Jazzy and in conflict with the range above; static peers would
    # reach outside the session.
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


# --------------------------------------------------------------------------- processes

#: Every process any ProcessManager of this interpreter started, in start order.
STARTED: list[RosProcess] = []


class RosProcess:
    """One started subprocess: its own process group, output in ``log_path``."""

    def __init__(self, name: str, argv: Sequence[str], popen: subprocess.Popen,
                 log_path: Path, log_file: IO[bytes], timeout: float | None, owner: str):
        self.name, self.argv, self.popen = name, list(argv), popen
        self.log_path, self._log_file = log_path, log_file
        self.owner = owner
        self.started = time.monotonic()
        self.timed_out = False
        self.stop_signals: list[str] = []
        self._timer: threading.Timer | None = None
        if timeout is not None:
            self._timer = threading.Timer(timeout, self._deadline)
            self._timer.daemon = True
            self._timer.start()

    def __repr__(self) -> str:
        state = "running" if self.running else f"exit {self.popen.returncode}"
        return f"<RosProcess {self.name} pid={self.pid} {state}>"

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        """Everything the process wrote to stdout and stderr so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def wait(self, timeout: float) -> int:
        """Wait for the process to end by itself; on timeout stop it and raise."""
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise TimeoutError(f"{self.name} (pid {self.pid}) did not exit within {timeout} s; "
                               f"stopped it. Output:\n{self.output()}") from None

    def wait_for_output(self, text: str, timeout: float) -> None:
        """Wait until ``text`` appears in the output; raise if it exits or times out first."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if not self.running:
                raise RuntimeError(f"{self.name} (pid {self.pid}) exited with "
                                   f"{self.popen.returncode} before printing {text!r}. "
                                   f"Output:\n{self.output()}")
            time.sleep(0.02)
        raise TimeoutError(f"{self.name} (pid {self.pid}) did not print {text!r} within "
                           f"{timeout} s. Output:\n{self.output()}")

    def stop(self, sigint_grace: float = 5.0, sigterm_grace: float = 3.0) -> int:
        """Stop the process group: SIGINT, then SIGTERM, then SIGKILL.  Returns the exit code."""
        if self._timer is not None:
            self._timer.cancel()
        for sig, grace in ((signal.SIGINT, sigint_grace), (signal.SIGTERM, sigterm_grace),
                           (signal.SIGKILL, 10.0)):
            if not self.running and not _group_alive(self.pid):
                break
            self.stop_signals.append(sig.name)
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline:
                if not self.running and not _group_alive(self.pid):
                    break
                time.sleep(0.02)
        self.popen.poll()
        self._close_log()
        return self.popen.returncode

    def _deadline(self) -> None:
        if self.running:
            self.timed_out = True
            self.stop()

    def _close_log(self) -> None:
        try:
            self._log_file.close()
        except OSError:
            pass

    def describe(self) -> str:
        state = "running" if self.running else f"exit code {self.popen.returncode}"
        extra = " (killed at its deadline)" if self.timed_out else ""
        stopped = f", stopped with {'/'.join(self.stop_signals)}" if self.stop_signals else ""
        return f"{self.name} (pid {self.pid}, {state}{extra}{stopped}): {' '.join(self.argv)}"


def _group_members(pgid: int) -> list[int]:
    """PIDs of the live (non-zombie) processes of process group ``pgid``."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        # fields after the parenthesised command: state ppid pgrp ...
        rest = stat[stat.rfind(")") + 2:].split()
        if len(rest) >= 3 and int(rest[2]) == pgid and rest[0] not in ("Z", "X"):
            members.append(int(entry))
    return members


def _group_alive(pgid: int) -> bool:
    return bool(_group_members(pgid))


class ProcessManager:
    """Starts and stops the subprocesses of one test (or of any caller).

    ``env`` is the base environment of every process (normally the isolated session
    environment); ``log_dir`` receives one ``<name>-<n>.log`` per process.
    """

    def __init__(self, env: Mapping[str, str], log_dir: Path, owner: str = "",
                 default_timeout: float = 60.0):
        self.env = dict(env)
        self.log_dir = Path(log_dir)
        self.owner = owner
        self.default_timeout = default_timeout
        self.processes: list[RosProcess] = []

    def start(self, argv: Sequence[str], name: str | None = None, timeout: float | None = -1,
              env: Mapping[str, str] | None = None, cwd: str | Path | None = None) -> RosProcess:
        """Start ``argv`` in a new process group.

        ``timeout``: wall-clock seconds after which the process is stopped and marked
        ``timed_out`` (default: the manager's ``default_timeout``; None: no deadline).
        ``env`` entries are added to the manager's environment.
        """
        if timeout == -1:
            timeout = self.default_timeout
        name = name or Path(str(argv[1] if len(argv) > 1 else argv[0])).stem
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}-{len(self.processes)}.log"
        log_file = open(log_path, "wb")
        full_env = dict(self.env)
        if env:
            full_env.update(env)
        popen = subprocess.Popen(list(map(str, argv)), stdout=log_file, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=full_env,
                                 cwd=str(cwd) if cwd else None, start_new_session=True)
        proc = RosProcess(name, list(map(str, argv)), popen, log_path, log_file, timeout, self.owner)
        self.processes.append(proc)
        STARTED.append(proc)
        return proc

    def start_python(self, script: str | Path, *args: object, **kwargs) -> RosProcess:
        """Run a Python script with this interpreter (the venv's): ``python -u script args``."""
        return self.start([sys.executable, "-u", str(script), *map(str, args)], **kwargs)

    def start_module(self, module: str, *args: object, **kwargs) -> RosProcess:
        """Run ``python -u -m module args``."""
        kwargs.setdefault("name", module.rsplit(".", 1)[-1])
        return self.start([sys.executable, "-u", "-m", module, *map(str, args)], **kwargs)

    def stop_all(self) -> None:
        """Stop every process of this manager that is still running (in reverse start order)."""
        for proc in reversed(self.processes):
            if proc.running or _group_alive(proc.pid):
                proc.stop()
            else:
                proc._close_log()
            if proc._timer is not None:
                proc._timer.cancel()

    def report(self, processes: Iterable[RosProcess] | None = None) -> list[tuple[str, str]]:
        """(title, output) per process, for a test report."""
        return [(f"subprocess {p.describe()}", p.output() or "<no output>")
                for p in (self.processes if processes is None else processes)]


def leftovers() -> list[str]:
    """Descriptions of started processes (or members of their groups) still alive."""
    out = []
    for proc in STARTED:
        members = _group_members(proc.pid)
        if proc.running or members:
            out.append(f"{proc.describe()} [test {proc.owner or '?'}; live group members: "
                       f"{members or [proc.pid]}]")
    return out


def kill_leftovers() -> None:
    for proc in STARTED:
        if proc.running or _group_alive(proc.pid):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            try:
                proc.popen.wait(5)
            except subprocess.TimeoutExpired:
                pass
