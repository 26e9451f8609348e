"""Running a campaign: every planned run not yet in the results file, in this process
(``--jobs 1``), in a local process pool (default) or on a Dask distributed cluster
(``--scheduler``), with one progress bar; each finished run is appended to
``runs.jsonl`` at once, so a stopped campaign resumes where it stopped.

A run goes through :func:`fcp_gait_ros.sim.run.run_scenario` in the direct layout (the
tick semantics of every layout); in a ROS layout through ``fcp-launch`` as a child
process (fcp_gait_ros.campaign.launcher, one run at a time).  A run that raises is recorded as an error (status
``error``, the exception and the last frames of its traceback), never a crash of the
campaign.  Ctrl-C stops the runs under way at their next tick (they are not recorded),
keeps every finished one and exits 130.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import sys
import time
import traceback
import uuid
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from fcp_gait_ros.campaign.plan import Plan, RunSpec
from fcp_gait_ros.campaign.results import ResultsFile
from fcp_gait_ros.campaign.stats import failed_criteria
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.scenario import parse_scenario
from fcp_gait_ros.sim.run import run_scenario

__all__ = ["execute", "SerialExecutor", "PoolExecutor", "DaskExecutor", "WorkerDied",
           "CampaignOutcome", "run_campaign", "make_record"]


#: ``RunSpec.until`` -> the predicate that ends the run early (``success.end_when_met``):
#: the criterion holds from the tick it first held, so the rest of the run cannot change it.
UNTIL = {
    "all_on_top": lambda run: run.all_on_top_at_s is not None,
    "all_past": lambda run: run.all_past_at_s is not None,
}


class WorkerDied(RuntimeError):
    """A worker process of the local pool died (not a run that raised: its process)."""


def execute(spec: dict, stop=None) -> dict:
    """Run one :class:`~fcp_gait_ros.campaign.plan.RunSpec` (as a dict) and return its
    outcome: status ``ok`` with the run summary, ``error`` with the exception, or
    ``interrupted`` (``stop.stopped`` became true).  Never raises for a run's failure."""
    start = time.perf_counter()
    where = {"run_id": spec["run_id"], "host": socket.gethostname(), "pid": os.getpid()}
    try:
        cfg = load_config(overrides=spec["overrides"])
        scenario = parse_scenario(spec["scenario"], spec["scenario_source"])
        result = run_scenario(cfg, scenario, ticks=spec["ticks"], keep_history=False, stop=stop,
                              until=UNTIL.get(spec.get("until")))
    except Exception as exc:
        return {**where, "status": "error", "error": f"{type(exc).__name__}: {exc}",
                "traceback": "".join(traceback.format_exc(limit=-4)),
                "wall_time_s": round(time.perf_counter() - start, 3)}
    if result.interrupted:
        return {**where, "status": "interrupted"}
    return {**where, "status": "ok", "summary": result.summary,
            "wall_time_s": round(time.perf_counter() - start, 3)}


class SerialExecutor:
    """The runs one after the other in this process (``--jobs 1``)."""
    name = "this process"

    def run(self, specs: list[dict]) -> Iterator[dict]:
        for spec in specs:
            yield execute(spec)

    def stop(self) -> list[dict]:
        return []

    def close(self) -> None:
        pass


class _EventStop:
    """run_scenario's stop flag, read from an event the campaign sets on Ctrl-C."""

    def __init__(self, event):
        self.event = event

    @property
    def stopped(self) -> bool:
        return self.event.is_set()


_WORKER_STOP = None


def _init_worker(event) -> None:
    global _WORKER_STOP
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the campaign stops its workers via the event
    _WORKER_STOP = _EventStop(event)


def _pool_execute(spec: dict) -> dict:
    return execute(spec, stop=_WORKER_STOP)


class PoolExecutor:
    """A local process pool of ``jobs`` workers (spawned: no PyBullet or thread state is
    inherited from this process)."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self.name = f"{jobs} local worker processes"
        ctx = multiprocessing.get_context("spawn")
        self.event = ctx.Event()
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                                        initargs=(self.event,))
        self.futures: dict = {}
        self.yielded: set = set()

    def run(self, specs: list[dict]) -> Iterator[dict]:
        self.futures = {self.pool.submit(_pool_execute, spec): spec for spec in specs}
        for future in as_completed(self.futures):
            try:
                outcome = future.result()
            except BrokenProcessPool as exc:
                raise WorkerDied(f"a worker process died ({exc})") from None
            self.yielded.add(future)
            yield outcome

    def stop(self) -> list[dict]:
        """Stop the runs under way at their next tick; the outcomes that finished but were
        not yet handed out."""
        self.event.set()
        self.pool.shutdown(wait=True, cancel_futures=True)
        return [f.result() for f in self.futures
                if f not in self.yielded and f.done() and not f.cancelled() and f.exception() is None]

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """The runs as futures of a Dask distributed cluster (``--scheduler ADDRESS``).

    Dask rather than Ray: pure Python, pip-installable on CPython 3.10-3.13 with no
    native build, and its futures (``client.submit`` / ``as_completed``) fit a bag of
    independent runs.  Its workers must have this project installed (the same version:
    a run's trajectory depends on the code).  A run whose worker dies is retried by the
    scheduler (``distributed.scheduler.allowed-failures``) and then recorded as an error.
    """

    def __init__(self, address: str, timeout_s: float = 30.0):
        from distributed import Client  # the optional extra [cluster]; only --scheduler needs it
        self.client = Client(address, timeout=timeout_s)
        self.name = f"the Dask cluster at {address}"
        self.futures: dict = {}
        self.yielded: set = set()
        self.token = uuid.uuid4().hex[:8]

    def run(self, specs: list[dict]) -> Iterator[dict]:
        from distributed import as_completed as dask_completed  # the optional extra [cluster]
        self.futures = {self.client.submit(execute, spec, key=f"fcp-run-{spec['run_id']}-{self.token}",
                                           pure=False): spec for spec in specs}
        for future in dask_completed(list(self.futures)):
            spec = self.futures[future]
            try:
                outcome = future.result()
            except Exception as exc:   # the task failed on the cluster itself (KilledWorker...)
                outcome = {"run_id": spec["run_id"], "status": "error",
                           "error": f"{type(exc).__name__}: {exc}", "host": None, "pid": None}
            self.yielded.add(future)
            future.release()
            yield outcome

    def stop(self) -> list[dict]:
        done = [f for f in self.futures if f not in self.yielded and f.status == "finished"]
        outcomes = [f.result() for f in done]
        self.client.cancel([f for f in self.futures if f not in self.yielded and f not in done])
        return outcomes

    def close(self) -> None:
        self.client.close()


def make_record(spec: RunSpec, outcome: dict, plan: Plan) -> dict:
    """The results-file line of one run."""
    record: dict[str, Any] = {
        "run_id": spec.run_id, "family": plan.family.name, "cell": spec.cell,
        "ensemble": spec.ensemble, "seed": spec.seed, "ticks": spec.ticks,
        "status": outcome["status"], "host": outcome.get("host"), "pid": outcome.get("pid"),
        "wall_time_s": outcome.get("wall_time_s"),
    }
    if spec.layout != "direct":           # a launched run: where it ran, and its comparison with direct
        record["layout"] = spec.layout
        for key in ("run_dir", "domain_id", "exit_code", "direct", "equal_to_direct"):
            if key in outcome:
                record[key] = outcome[key]
    if outcome["status"] == "ok":
        failed = failed_criteria(outcome["summary"], plan.family.success, outcome.get("equal_to_direct"))
        record.update(success=not failed, failed=failed, summary=outcome["summary"])
    else:
        record.update(success=None, failed=None, error=outcome.get("error"),
                      traceback=outcome.get("traceback"))
        if outcome.get("output") is not None:
            record["output"] = outcome["output"]
    return record


@dataclass
class CampaignOutcome:
    planned: int
    already_done: int
    ran: int = 0
    errors: int = 0
    successes: int = 0
    interrupted: bool = False
    worker_died: str | None = None
    wall_time_s: float = 0.0
    torn_line: str | None = None
    records: dict = field(default_factory=dict)


def pending_runs(plan: Plan, records: dict, retry_errors: bool = False) -> list[RunSpec]:
    """The planned runs not in ``records`` (and, with ``retry_errors``, those that raised)."""
    out = []
    for spec in plan.runs:
        rec = records.get(spec.run_id)
        if rec is None or (retry_errors and rec.get("status") != "ok"):
            out.append(spec)
    return out


def run_campaign(plan: Plan, results: ResultsFile, executor, *, retry_errors: bool = False,
                 progress: bool = True, stream=None, todo: Iterable[RunSpec] | None = None) -> CampaignOutcome:
    """Run the pending runs of ``plan`` on ``executor``, appending each to ``results``
    (already loaded).  Returns what happened; never raises for a run's failure."""
    stream = sys.stderr if stream is None else stream
    records = results.records
    todo = pending_runs(plan, records, retry_errors) if todo is None else list(todo)
    outcome = CampaignOutcome(planned=len(plan.runs), already_done=len(plan.runs) - len(todo),
                              torn_line=results.torn, records=records)
    by_id = {spec.run_id: spec for spec in todo}
    tty = hasattr(stream, "isatty") and stream.isatty()
    bar = tqdm(total=len(todo), desc=plan.family.name, unit="run", file=stream, disable=not progress,
               mininterval=0.5 if tty else 30.0, ascii=not tty, dynamic_ncols=tty)
    start = time.perf_counter()

    def record(result: dict) -> None:
        if result["status"] == "interrupted":
            return
        rec = make_record(by_id[result["run_id"]], result, plan)
        results.append(rec)
        outcome.ran += 1
        outcome.errors += rec["status"] != "ok"
        outcome.successes += bool(rec["success"])
        bar.update(1)
        bar.set_postfix_str(f"{outcome.successes} ok, {outcome.ran - outcome.successes - outcome.errors} "
                            f"failed, {outcome.errors} errors", refresh=False)

    try:
        if todo:
            for result in executor.run([spec.as_dict() for spec in todo]):
                record(result)
    except KeyboardInterrupt:
        outcome.interrupted = True
        bar.write("fcp-campaign: interrupted: stopping the runs under way (finished runs are kept)", file=stream)
        for result in executor.stop():
            record(result)
    except WorkerDied as exc:
        outcome.worker_died = str(exc)
        executor.stop()
    finally:
        bar.close()
        outcome.wall_time_s = time.perf_counter() - start
    return outcome
