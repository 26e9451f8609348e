"""``fcp-campaign``: run a family of perturbed runs and report success rates per cell.

    fcp-campaign FAMILY.yaml|NAME [--jobs N] [--out DIR] [--repeats N] [--duration S]
                 [--cell KEY=VALUE ...] [--param KEY:=VALUE ...] [--scheduler ADDRESS] [--retry-errors]
                 [--layout direct|single-process|processes] [--compare-direct]
                 [--run-timeout S] [--dry-run] [--quiet]

Every (cell, repeat) of the family runs in the family's layout (default direct; ``--layout``
replaces it; a ROS layout runs each run through ``fcp-launch`` as a child process, one at a
time, fcp_gait_ros.campaign.launcher); finished runs go to
``DIR/runs.jsonl`` at once, and a re-run with the same ``--out`` skips them (resume).
``--param KEY:=VALUE`` (as ``fcp-launch --param``) lays a setting over the family's
``params:`` -- the same cells and seeds with a candidate setting, for an A/B against the
shipped family; its runs are runs of their own (their ids hash the setting), and their
default folder is ``runs/campaigns/<family name>+<the settings' hash>``.
Then ``DIR/cells.json``, ``cells.md``, ``success.png`` and, for a family with a capability
axis, ``capability.png`` are written (docs/campaigns.md).
Exit codes: 0 every planned run is done; 1 some run raised (recorded as an error) or a
worker process died; 2 a bad family file, option or results file (one line naming
the file and key); 130 stopped with Ctrl-C (finished runs are kept).
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import signal
import sys
from pathlib import Path

import yaml

from fcp_gait_ros.campaign.api import default_out_dir, finish, make_executor
from fcp_gait_ros.campaign.family import LAYOUTS, FamilyError, load_family, with_params
from fcp_gait_ros.campaign.plan import plan_family
from fcp_gait_ros.campaign.results import ResultsError, ResultsFile
from fcp_gait_ros.campaign.runner import pending_runs, run_campaign
from fcp_gait_ros.core.errors import OptionError
from fcp_gait_ros.core.options import parse_param_overrides

__all__ = ["main", "build_parser"]

PROG = "fcp-campaign"
EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The real-time factor per core assumed by --dry-run before any run of the family is done.
ASSUMED_RTF = 1.5
#: The same for the ROS layouts (the processes layout on 2 busy cores), and the wall
#: seconds a launched run adds to its simulated ones (start-up of its processes, tear-down).
ASSUMED_RTF_ROS = {"processes": 0.3, "single-process": 0.8}
LAUNCH_OVERHEAD_S = 15.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run a family of perturbed runs (direct layout, or "
                                "fcp-launch in a ROS layout) and report success rates per cell (docs/campaigns.md).")
    p.add_argument("family", help="a family file, or the name of a shipped one (config/families/)")
    p.add_argument("--jobs", type=int, default=None,
                   help=f"local worker processes (default: the number of cores, {os.cpu_count()}; "
                        "1 runs in this process)")
    p.add_argument("--out", type=Path, default=None,
                   help="the campaign folder (default runs/campaigns/<family name>); re-using it resumes")
    p.add_argument("--repeats", type=int, default=None, help="perturbed repeats per cell (replaces the file's)")
    p.add_argument("--duration", type=float, default=None, help="run length [s] of every run (replaces the file's)")
    p.add_argument("--cell", action="append", default=[], metavar="KEY=VALUE",
                   help="run only the cells (grid key) or ensemble members (ensemble key) where KEY has "
                        "VALUE (YAML); repeatable: the values given for one key are alternatives, "
                        "different keys must all match")
    p.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE",
                   help="a setting laid over the family's params for every run, e.g. gait.kd:=7.0 (repeatable; "
                        "default folder runs/campaigns/<name>+<hash>)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="send the runs to the Dask distributed scheduler at ADDRESS (tcp://host:8786); "
                        "needs the [cluster] extra")
    p.add_argument("--retry-errors", action="store_true", help="run again the runs recorded as errors")
    p.add_argument("--layout", choices=LAYOUTS, default=None,
                   help="the layout of every run (replaces the family's layout:, default direct); a ROS layout "
                        "runs each run through fcp-launch, one at a time")
    p.add_argument("--compare-direct", action="store_true", default=None,
                   help="ROS layouts: also run each run in direct and record whether the trajectories are equal "
                        "(the family's compare_direct: true does the same)")
    p.add_argument("--run-timeout", type=float, default=None, metavar="S",
                   help="ROS layouts: wall seconds one launched run may take (default 180 + 10 x its sim seconds)")
    p.add_argument("--dry-run", action="store_true", help="validate and show the plan; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _parse_cells(items: list[str]) -> dict[str, list]:
    """``--cell KEY=VALUE`` options as KEY -> the values given for it, in order."""
    out: dict[str, list] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise FamilyError("--cell", item, "expected KEY=VALUE")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise FamilyError("--cell", item, f"the value is not valid YAML ({exc})") from None
        out.setdefault(key.strip(), []).append(value)
    return out


def _variant_name(name: str, params: dict) -> str:
    """The default folder's name of a family with ``--param`` settings: ``NAME+HASH``
    (8 hex digits of the settings), so a variant never resumes into the family's runs."""
    if not params:
        return name
    text = json.dumps(params, sort_keys=True, default=str)
    return f"{name}+{hashlib.sha256(text.encode()).hexdigest()[:8]}"


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM (``kill PID``, a batch system's time limit) stops the campaign as Ctrl-C does:
    the runs under way stop, the finished ones are kept and the workers end.  Without it
    SIGTERM ended this process alone and left its workers running.  (A campaign started
    with ``&`` from a script inherits SIGINT ignored, so SIGTERM is how it is stopped.)"""
    def interrupt(signum, frame):
        raise KeyboardInterrupt
    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:                      # not the main thread (a caller's): leave it alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    err = sys.stderr
    try:
        if args.jobs is not None and args.jobs < 1:
            raise FamilyError("--jobs", str(args.jobs), "must be >= 1")
        if args.jobs is not None and args.scheduler is not None:
            raise FamilyError("--jobs", str(args.jobs), "the cluster's workers run the runs with --scheduler")
        if args.duration is not None and not args.duration > 0:
            raise FamilyError("--duration", str(args.duration), "must be > 0")
        if args.repeats is not None and args.repeats < 1:
            raise FamilyError("--repeats", str(args.repeats), "must be >= 1")
        if args.run_timeout is not None and not args.run_timeout > 0:
            raise FamilyError("--run-timeout", str(args.run_timeout), "must be > 0")
        family = load_family(args.family)
        try:
            params = parse_param_overrides(args.param)
        except OptionError as exc:
            raise FamilyError(PROG, "--param", str(exc)) from None
        if params:
            family = with_params(family, params)
        plan = plan_family(family, repeats=args.repeats, duration_s=args.duration, only=_parse_cells(args.cell),
                           layout=args.layout, compare_direct=args.compare_direct)
        if plan.layout != "direct":
            if args.jobs is not None and args.jobs > 1:
                raise FamilyError("--jobs", str(args.jobs), f"layout {plan.layout} runs one run at a time (a "
                                  "processes run is 23 processes; on 2 cores two at once would time each other)")
            if args.scheduler is not None:
                raise FamilyError("--scheduler", args.scheduler, f"layout {plan.layout} runs through fcp-launch "
                                  "on this machine, one run at a time")
        elif args.run_timeout is not None:
            raise FamilyError("--run-timeout", str(args.run_timeout), "applies to a ROS layout (--layout)")
        out_dir = args.out if args.out is not None else default_out_dir(_variant_name(family.name, params))
        results = ResultsFile(out_dir / "runs.jsonl")
        results.load()
    except (FamilyError, ResultsError) as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return EXIT_USAGE
    if results.torn is not None:
        print(f"{PROG}: {results.path}: the last line was torn (a killed campaign?); set aside in "
              f"{results.path.name}.corrupt, its run runs again: {results.torn[:80]!r}", file=err)
    if params:
        print(f"{PROG}: laid over the family's params: "
              + ", ".join(f"{k}: {json.dumps(v, default=str)}" for k, v in params.items()), file=err)
    todo = pending_runs(plan, results.records, args.retry_errors)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if plan.layout != "direct":
        jobs = 1
    done = len(plan.runs) - len(todo)
    foreign = len(set(results.records) - {r.run_id for r in plan.runs})
    print(f"{PROG}: family '{family.name}'"
          + (f" (layout {plan.layout}{', compared with direct' if plan.compare_direct else ''})"
             if plan.layout != "direct" else "")
          + f": {len(plan.cells)} cell(s), {len(plan.runs)} runs "
          f"({len(plan.runs) // max(1, len(plan.cells))} per cell), {done} already in {results.path}, "
          f"{len(todo)} to run ({plan.sim_seconds(todo):g} s simulated)"
          + (f"; {foreign} other run(s) in the file belong to no run of this plan" if foreign else ""), file=err)
    if args.dry_run:
        _print_plan(plan, results.records, todo, jobs if args.scheduler is None else None, err)
        return EXIT_OK
    try:
        executor = make_executor(args.jobs, args.scheduler, todo, plan, out_dir, args.run_timeout)
    except ImportError:
        print(f"{PROG}: error: --scheduler needs Dask distributed: pip install 'fcp_gait_ros[cluster]'", file=err)
        return EXIT_USAGE
    except (OSError, TimeoutError) as exc:
        print(f"{PROG}: error: --scheduler {args.scheduler}: cannot connect ({exc})", file=err)
        return EXIT_FAIL
    try:
        with _terminate_as_interrupt():
            outcome = run_campaign(plan, results, executor, retry_errors=args.retry_errors,
                                   progress=not args.quiet, stream=err, todo=todo)
    finally:
        executor.close()
        results.close()
    agg, paths = finish(plan, results, outcome, executor, out_dir, [PROG, *argv])
    r = agg["runs"]
    total_k = sum(c["successes"] for c in agg["cells"])
    total_n = sum(c["n"] for c in agg["cells"])
    print(f"{PROG}: ran {outcome.ran} run(s) in {outcome.wall_time_s:.1f} s on {executor.name}; "
          f"{r['done']}/{r['planned']} done, {total_k}/{total_n} successes, {r['errors']} error(s), "
          f"{r['missing']} missing; wrote {paths['json']}, {paths['md'].name}, {paths['png'].name}"
          + (f", {paths['capability_png'].name}" if "capability_png" in paths else ""), file=err)
    for cell in agg["cells"]:
        rate = "–" if cell["success_rate"] is None else f"{cell['success_rate']:.0%}"
        ci = "" if cell["wilson95"] is None else f" [{cell['wilson95'][0]:.2f}, {cell['wilson95'][1]:.2f}]"
        eq = cell.get("equal_to_direct") or {}
        print(f"  {cell['label']}: {cell['successes']}/{cell['n']} {rate}{ci}"
              + (f", {cell['errors']} error(s)" if cell["errors"] else "")
              + (f", equal to direct {eq['equal']}/{eq['compared']}" if eq.get("compared") else ""), file=err)
    if outcome.interrupted:
        print(f"{PROG}: interrupted; re-run the same command to resume", file=err)
        return EXIT_INTERRUPTED
    if outcome.worker_died:
        print(f"{PROG}: error: {outcome.worker_died}; the finished runs are saved, re-run to resume", file=err)
        return EXIT_FAIL
    if r["errors"]:
        first = next(rec for rec in results.records.values()
                     if rec.get("status") != "ok" and rec["run_id"] in {s.run_id for s in plan.runs})
        print(f"{PROG}: {r['errors']} run(s) raised; e.g. seed {first['seed']} of {first['cell']}: "
              f"{first.get('error')} (their tracebacks are in {results.path.name}; --retry-errors runs them again)",
              file=err)
        return EXIT_FAIL
    return EXIT_OK


def _print_plan(plan, records, todo, jobs, err) -> None:
    todo_ids = {r.run_id for r in todo}
    for cell in plan.cells:
        pending = sum(1 for r in cell.runs if r.run_id in todo_ids)
        print(f"  {cell.label}: {len(cell.runs)} runs of {cell.runs[0].ticks * plan.control_dt_s:g} s, {pending} to run",
              file=err)
    sim = plan.sim_seconds(todo)
    if plan.layout != "direct":
        _print_launch_plan(plan, records, todo, err)
        return
    direct = [rec for rec in records.values() if rec.get("status") == "ok" and rec.get("layout", "direct") == "direct"]
    sims = [rec["summary"]["sim_time_s"] for rec in direct]
    walls = [rec["summary"]["wall_time_s"] for rec in direct]
    rtf, basis = ((sum(sims) / sum(walls), f"RTF {sum(sims) / sum(walls):.2f} measured on {len(sims)} done run(s)")
                  if walls and sum(walls) > 0 else (ASSUMED_RTF, f"an assumed RTF {ASSUMED_RTF} per core"))
    if jobs is None:
        print(f"{PROG}: dry run: {sim:g} s simulated to run: {sim / rtf:.0f} s of worker time at {basis}", file=err)
    else:
        print(f"{PROG}: dry run: {sim:g} s simulated to run: about {sim / rtf / jobs:.0f} s wall on {jobs} "
              f"worker(s) at {basis}", file=err)


def _print_launch_plan(plan, records, todo, err) -> None:
    """A ROS layout's estimate: the runs one after the other, each its whole wall time
    (start-up, the run, tear-down, and the direct run of compare_direct)."""
    done = [rec for rec in records.values() if rec.get("status") == "ok" and rec.get("layout") == plan.layout]
    sim_done = sum(rec["summary"]["sim_time_s"] for rec in done)
    wall_done = sum((rec.get("wall_time_s") or 0.0) + ((rec.get("direct") or {}).get("wall_time_s") or 0.0)
                    for rec in done)
    sim = plan.sim_seconds(todo)
    if done and sim_done > 0 and wall_done > 0:
        per_s = wall_done / sim_done
        basis = f"{per_s:.2f} wall s per sim s measured on {len(done)} done run(s), start-up included"
        wall = sim * per_s
    else:
        rtf = ASSUMED_RTF_ROS[plan.layout]
        wall = sim / rtf + LAUNCH_OVERHEAD_S * len(todo) + (sim / ASSUMED_RTF if plan.compare_direct else 0.0)
        basis = (f"an assumed RTF {rtf} ({plan.layout}) and {LAUNCH_OVERHEAD_S:g} s of start-up per run"
                 + (f", plus the direct comparisons at RTF {ASSUMED_RTF}" if plan.compare_direct else ""))
    print(f"{PROG}: dry run: {sim:g} s simulated to run in {len(todo)} launched run(s), one at a time: about "
          f"{wall:.0f} s wall ({wall / 60:.1f} min) at {basis}", file=err)


if __name__ == "__main__":
    sys.exit(main())
