"""A campaign's runs in a ROS layout (``fcp-campaign --layout processes``, a family's
``layout:``): each run is one ``fcp-launch`` child process, one after the other.

The campaign layer imports only core and sim (test/test_layers.py), so the launcher's
command line is the contract.  For each run spec:

* the run folder is ``OUT/runs/<run_id>/``: the run's scenario mapping written as
  ``scenario.yaml``, the launcher's output in ``launcher.log``, and the launcher's own run
  folder (``summary.json``, ``logs/``; with ``record``, the bag ``run.mcap``);
* the config overrides (the perturbation seed included) go as ``--param key:=value``
  (YAML, as the launcher and ROS read them: every value comes back equal);
* every run gets a ROS domain of its own (:class:`DomainLease`: ids 101..199, a lock file
  per id held for the run, so campaigns running at once never share one, and the test
  sessions' ids 1..100 are never used), and the launcher keeps it on this host
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the loopback-only transport);
* a wall-clock timeout (default :func:`default_timeout_s`), after which the launcher is
  stopped as Ctrl-C would (SIGINT; SIGTERM and SIGKILL if it does not go): it stops every
  node of its graph;
* the launcher's ``summary.json`` is the run's summary in ``runs.jsonl``, as for a direct
  run.  A launcher that fails (an exit code other than 0, no summary, the timeout) is a
  run with status ``error``, its exit and the last lines of its output; never a crash of
  the campaign.
* ``compare_direct``: the same spec also runs in the direct layout, in this process
  (:func:`fcp_gait_ros.campaign.runner.execute`); the record holds both shas and
  ``equal_to_direct``.

One run at a time: a processes run is 23 processes, on 2 cores the machine's whole.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import yaml

from fcp_gait_ros.campaign.runner import execute
from fcp_gait_ros.core.config import load_config

__all__ = ["DOMAIN_IDS", "LOCK_DIR", "DomainLease", "default_timeout_s", "param_text", "launcher_argv",
           "run_launched", "compare_direct", "LaunchExecutor", "OUTPUT_TAIL_LINES"]

#: ROS domain ids of campaign runs (the test sessions take 1..100, test/rosproc.py).
DOMAIN_IDS = range(101, 200)
LOCK_DIR = Path(tempfile.gettempdir()) / "fcp_gait_ros-campaign-domains"
#: lines of the launcher's output kept in the record of a failed run
OUTPUT_TAIL_LINES = 30
#: a stopped launcher's grace before SIGTERM, and after it before SIGKILL [s] (it stops
#: its own nodes first: SIGINT, 5 s, SIGTERM, 3 s, SIGKILL each)
STOP_GRACE_S = (25.0, 10.0)


def default_timeout_s(sim_s: float) -> float:
    """Wall seconds a launched run may take: start-up (up to a minute on a busy machine),
    ten wall seconds per simulated second (the processes layout runs at RTF ~0.3 on 2
    cores), and a margin for a restarted node's rejoin wait (at most 30 s each)."""
    return 180.0 + 10.0 * sim_s


class DomainLease:
    """A ROS domain id for one run: the first free of ``ids`` (from a rotating start),
    held by an exclusive lock on ``LOCK_DIR/<id>.lock`` until :meth:`release`."""

    _turn = 0

    def __init__(self, ids: range = DOMAIN_IDS, lock_dir: Path = LOCK_DIR):
        lock_dir.mkdir(parents=True, exist_ok=True)
        n = len(ids)
        start = (os.getpid() + DomainLease._turn) % n
        DomainLease._turn += 1            # the next run of this campaign takes another id
        self.domain_id: int | None = None
        self._file: IO[str] | None = None
        for k in range(n):
            candidate = ids[(start + k) % n]
            f = open(lock_dir / f"{candidate}.lock", "w")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            f.write(f"{os.getpid()}\n")
            f.flush()
            self.domain_id, self._file = candidate, f
            return
        raise RuntimeError(f"every ROS domain id {ids.start}..{ids.stop - 1} is held by another campaign "
                           f"run ({lock_dir})")

    def release(self) -> None:
        if self._file is not None:
            self._file.close()            # closing drops the lock
            self._file = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def param_text(key: str, value) -> str:
    """``key:=value`` with the value as YAML that reads back equal (``1e-05`` would be a
    string to YAML 1.1; ``1.0e-05`` is the float)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=2**31).strip()
    if text.endswith("\n..."):
        text = text[:-4].strip()
    elif text.endswith("..."):
        text = text[:-3].strip()
    return f"{key}:={text}"


def launcher_argv(spec: dict, run_dir: Path, scenario_file: Path, domain_id: int, control_dt_s: float) -> list[str]:
    """The fcp-launch command of one run spec."""
    argv = [sys.executable, "-m", "fcp_gait_ros.launch.cli", "--layout", spec["layout"],
            "--scenario", str(scenario_file), "--duration", repr(spec["ticks"] * control_dt_s),
            "--run-dir", str(run_dir), "--domain-id", str(domain_id)]
    for key, value in spec["overrides"].items():
        argv += ["--param", param_text(key, value)]
    if spec.get("record"):
        argv += ["--record", str(run_dir / "run.mcap")]
    return argv


def _tail(path: Path, lines: int = OUTPUT_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.replace("\r", "\n").rstrip().splitlines()[-lines:])


def _exit_text(code: int) -> str:
    if code < 0:
        try:
            return f"exit code {code} (killed by {signal.Signals(-code).name})"
        except ValueError:
            pass
    return f"exit code {code}"


def _stop(proc: subprocess.Popen) -> None:
    """Stop a launcher as Ctrl-C would (it stops its nodes), harder if it does not go."""
    for sig, grace in ((signal.SIGINT, STOP_GRACE_S[0]), (signal.SIGTERM, STOP_GRACE_S[1]), (signal.SIGKILL, 10.0)):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(grace)
            return
        except subprocess.TimeoutExpired:
            continue


def run_launched(spec: dict, out_dir: Path, *, timeout_s: float | None = None,
                 run_dir: Path | None = None) -> dict:
    """Run one spec (as a dict, ``layout`` a ROS layout) through fcp-launch; its outcome as
    :func:`fcp_gait_ros.campaign.runner.execute` gives one, with ``run_dir``,
    ``domain_id``, ``exit_code`` and, on failure, ``output`` (the last lines of the
    launcher's).  The run folder is ``run_dir``, by default ``out_dir/runs/<run_id>``; it
    is emptied first.  Never raises for a run's failure; Ctrl-C stops the launcher and is
    raised."""
    start = time.perf_counter()
    run_dir = Path(out_dir) / "runs" / spec["run_id"] if run_dir is None else Path(run_dir)
    where = {"run_id": spec["run_id"], "host": socket.gethostname(), "layout": spec["layout"],
             "run_dir": str(run_dir)}
    try:
        cfg = load_config(overrides=spec["overrides"])
    except Exception as exc:
        return {**where, "pid": None, "status": "error", "error": f"{type(exc).__name__}: {exc}"}
    if run_dir.exists():
        shutil.rmtree(run_dir)            # a run that ran before (an error retried, an interrupted one)
    run_dir.mkdir(parents=True)
    scenario_file = run_dir / "scenario.yaml"
    scenario_file.write_text(f"# run {spec['run_id']} of a campaign (cell {json.dumps(spec['cell'])}, "
                             f"seed {spec['seed']}); from {spec['scenario_source']}\n"
                             + yaml.safe_dump(spec["scenario"], sort_keys=False))
    timeout_s = default_timeout_s(spec["ticks"] * cfg.sim.control_dt_s) if timeout_s is None else timeout_s
    log_path = run_dir / "launcher.log"
    with DomainLease() as lease:
        argv = launcher_argv(spec, run_dir, scenario_file, lease.domain_id, cfg.sim.control_dt_s)
        # FCP_PARENT_PID: the launcher stops (SIGTERM from the kernel) if this campaign dies
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   FCP_PARENT_PID=str(os.getpid()))
        env.pop("ROS_LOCALHOST_ONLY", None)
        env.pop("ROS_STATIC_PEERS", None)
        with open(log_path, "wb") as log:
            log.write((" ".join(argv) + "\n").encode())
            log.flush()
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    env=env, start_new_session=True)
            timed_out = False
            try:
                try:
                    proc.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    timed_out = True
                    _stop(proc)
            except BaseException:         # Ctrl-C (or the campaign stopped): the launcher stops its graph
                _stop(proc)
                raise
    where.update(pid=proc.pid, domain_id=lease.domain_id, exit_code=proc.returncode,
                 wall_time_s=round(time.perf_counter() - start, 3))
    summary_path = run_dir / "summary.json"
    if timed_out:
        return {**where, "status": "error", "error": f"fcp-launch did not finish within {timeout_s:g} s "
                f"(stopped; {_exit_text(proc.returncode)})", "output": _tail(log_path)}
    if proc.returncode != 0 or not summary_path.is_file():
        what = "wrote no summary" if proc.returncode == 0 else f"exited with {_exit_text(proc.returncode)}"
        return {**where, "status": "error", "error": f"fcp-launch {what}", "output": _tail(log_path)}
    try:
        summary = json.loads(summary_path.read_text())
    except ValueError as exc:
        return {**where, "status": "error", "error": f"{summary_path}: not JSON ({exc})", "output": _tail(log_path)}
    return {**where, "status": "ok", "summary": summary}


def compare_direct(spec: dict, outcome: dict) -> dict:
    """The outcome with the same spec run in direct (this process): ``direct`` (its sha,
    forward, fallen, wall time, or its error) and ``equal_to_direct``."""
    d = execute({**spec, "layout": "direct"})
    if d["status"] != "ok":
        return {**outcome, "direct": {"status": d["status"], "error": d.get("error")}, "equal_to_direct": None}
    s = d["summary"]
    direct = {"status": "ok", "trajectory_sha256": s["trajectory_sha256"], "forward_m": s["forward_m"],
              "fallen": s["fallen"], "wall_time_s": d["wall_time_s"]}
    return {**outcome, "direct": direct,
            "equal_to_direct": outcome["summary"]["trajectory_sha256"] == s["trajectory_sha256"]}


class LaunchExecutor:
    """The runs one after the other, each through fcp-launch (module docstring)."""

    def __init__(self, out_dir: Path, layout: str, timeout_s: float | None = None):
        self.out_dir, self.timeout_s = Path(out_dir), timeout_s
        self.name = f"fcp-launch --layout {layout}, one run at a time"

    def run(self, specs: list[dict]) -> Iterator[dict]:
        for spec in specs:
            outcome = run_launched(spec, self.out_dir, timeout_s=self.timeout_s)
            if outcome["status"] == "ok" and spec.get("compare_direct"):
                outcome = compare_direct(spec, outcome)
            yield outcome

    def stop(self) -> list[dict]:
        return []                         # the launcher under way was stopped where Ctrl-C reached it

    def close(self) -> None:
        pass
