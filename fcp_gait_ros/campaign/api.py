"""A campaign as one call, for programs (the results page) and the command line.

:func:`run_family` loads a family, plans it, runs what its results file lacks and writes
the aggregate (cells.json, cells.md, success.png); ``fcp-campaign`` is this plus its
options, messages and exit codes (fcp_gait_ros.campaign.cli).
"""
from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from fcp_gait_ros.campaign.family import load_family
from fcp_gait_ros.campaign.launcher import LaunchExecutor
from fcp_gait_ros.campaign.outputs import campaign_aggregate, write_outputs
from fcp_gait_ros.campaign.plan import Plan, plan_family
from fcp_gait_ros.campaign.results import ResultsFile
from fcp_gait_ros.campaign.runner import (
    CampaignOutcome,
    DaskExecutor,
    PoolExecutor,
    SerialExecutor,
    pending_runs,
    run_campaign,
)

__all__ = ["FamilyRun", "default_out_dir", "make_executor", "finish", "run_family"]


@dataclass
class FamilyRun:
    """A finished (or interrupted) campaign: its plan, what ran, the aggregate, the files."""
    plan: Plan
    outcome: CampaignOutcome
    aggregate: dict
    paths: dict
    executor: str


def default_out_dir(family_name: str) -> Path:
    return Path("runs") / "campaigns" / family_name


def make_executor(jobs: int | None, scheduler: str | None, todo: Sequence, plan: Plan | None = None,
                  out_dir: Path | None = None, run_timeout_s: float | None = None) -> object:
    """Dask (``scheduler``), this process (one job, or at most one run to do) or a local
    pool; a plan in a ROS layout: fcp-launch children, one at a time, into ``out_dir``."""
    if plan is not None and plan.layout != "direct":
        if scheduler is not None or (jobs is not None and jobs > 1):
            raise ValueError(f"layout {plan.layout} runs one run at a time (a processes run is 23 processes): "
                             "no --jobs above 1, no --scheduler")
        return LaunchExecutor(out_dir if out_dir is not None else default_out_dir(plan.family.name), plan.layout,
                              run_timeout_s)
    if scheduler is not None:
        return DaskExecutor(scheduler)
    jobs = jobs if jobs is not None else (os.cpu_count() or 1)
    if jobs == 1 or len(todo) <= 1:
        return SerialExecutor()
    return PoolExecutor(min(jobs, len(todo)))


def finish(plan: Plan, results: ResultsFile, outcome: CampaignOutcome, executor, out_dir: Path,
           command: Sequence[str]) -> tuple[dict, dict]:
    """The aggregate of everything in the results file, written next to it."""
    agg = campaign_aggregate(plan, results.records, command=list(command), wall_time_s=outcome.wall_time_s,
                             executor=executor.name)
    return agg, write_outputs(agg, out_dir)


def run_family(family: str | Path, out_dir: Path | None = None, *, jobs: int | None = None,
               scheduler: str | None = None, repeats: int | None = None, duration_s: float | None = None,
               progress: bool = True, stream=None, command: Sequence[str] | None = None,
               layout: str | None = None, compare_direct: bool | None = None,
               run: bool = True) -> FamilyRun:
    """Run the shipped family ``family`` (or a family file), resuming from ``out_dir``'s
    results file (default runs/campaigns/<name>); ``layout`` / ``compare_direct`` replace
    the family's.  FamilyError / ResultsError on a bad family or results file; a run that
    raises is recorded, not raised.  In a ROS layout ``jobs`` is ignored (one run at a time).
    ``run=False``: nothing runs; the aggregate counts the runs not in the file as missing."""
    stream = sys.stderr if stream is None else stream
    fam = load_family(family)
    plan = plan_family(fam, repeats=repeats, duration_s=duration_s, layout=layout, compare_direct=compare_direct)
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(fam.name)
    results = ResultsFile(out_dir / "runs.jsonl")
    results.load()
    todo = pending_runs(plan, results.records) if run else []
    executor = make_executor(None if plan.layout != "direct" else jobs, scheduler, todo, plan, out_dir)
    try:
        outcome = run_campaign(plan, results, executor, progress=progress, stream=stream, todo=todo)
    finally:
        executor.close()
        results.close()
    agg, paths = finish(plan, results, outcome, executor, out_dir,
                        command if command is not None else ["fcp-campaign", str(family)])
    return FamilyRun(plan, outcome, agg, paths, executor.name)
