"""``fcp-report``: the figures of a run, and the results page.

::

    fcp-report RUN_DIR|HISTORY.npz|BAG.mcap [--out DIR] [--gait-window T0:T1] [--title TEXT]
               [--snapshots] [--scenario NAME|FILE] [--times T,T,...] [--dpi N]
               [--animation] [--animation-speed X] [--animation-window T0:T1] [--animation-format gif|mp4]
    fcp-report --results [--duration S] [--layout direct|processes] [--jobs J]
               [--scenarios flat,turn,...] [--rough-seeds 1,2,3,4,5] [--runs-dir DIR]
               [--docs DIR] [--no-snapshots] [--config FILE]

The first form writes ``contacts.png`` (first legs' contact points, Fig. 11 analogue),
``gait.png`` (gait diagram) and ``paths.png`` (trunk paths) into ``--out`` (default: the
run folder, or the folder of the bag / history file) and prints their paths; and
``snapshots.png`` when the run folder holds ``snapshots.npz`` (frames the simulator
rendered during the run, ``fcp-launch --snapshot-times``) or with ``--snapshots``,
rendered from a direct re-run of the run's scenario (``--scenario`` overrides it;
``--times`` chooses the frames); and ``animation.gif`` when the run folder holds
``animation.npz`` (``fcp-launch --animation``) or with ``--animation``, then rendered by a
direct re-run (fcp_gait_ros.report.animation).  The second runs
every shipped scenario and writes ``docs/results.md`` (fcp_gait_ros.report.results).

Errors are one line on stderr (``fcp-report: error: ...``), exit code 1 (2 for a usage
error), no traceback (``FCP_REPORT_DEBUG=1`` shows it).  Progress goes to stderr, the
paths written to stdout.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path

from fcp_gait_ros.campaign.family import FamilyError, list_families, load_family
from fcp_gait_ros.campaign.results import ResultsError
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.options import parse_times
from fcp_gait_ros.report import results as R
from fcp_gait_ros.report.animation import make_animation
from fcp_gait_ros.report.errors import ReportError
from fcp_gait_ros.report.run_figures import GAIT_WINDOW_S, PROG, REPO, make_figures

__all__ = ["main", "build_parser"]
def _parse_window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T0:T1 in seconds, got {text!r}") from None
    if not (0 <= a < b):
        raise argparse.ArgumentTypeError(f"expected 0 <= T0 < T1, got {text!r}")
    return a, b


def default_families() -> list[str]:
    """The families of ``--results`` without ``--families``: every shipped one of the direct
    layout (one in a ROS layout -- fcp-launch, one run at a time, half an hour -- only when named)."""
    return [n for n in list_families() if load_family(n).layout == "direct"]


def _parse_families(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    known = list_families()
    for n in names:
        if n not in known:
            raise argparse.ArgumentTypeError(f"unknown family {n!r}; shipped: {', '.join(known)}")
    return names


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Figures of a run (a run folder, a history.npz or an MCAP bag), "
                               "or, with --results, the results page docs/results.md.")
    p.add_argument("input", nargs="?", metavar="RUN_DIR|BAG.mcap",
                   help="run folder (summary.json + history.npz), history.npz or bag")
    p.add_argument("--out", metavar="DIR", help="folder for the PNG files (default: next to the input)")
    p.add_argument("--title", help="name used in the figure titles (default: the scenario)")
    p.add_argument("--gait-window", type=_parse_window, metavar="T0:T1",
                   help=f"time window of the gait diagram [s] (default: whole run up to 20 s, "
                        f"else {GAIT_WINDOW_S:g} s from 5 s)")
    p.add_argument("--snapshots", action="store_true",
                   help="also snapshots.png: re-run the scenario (direct layout) and render frames")
    p.add_argument("--scenario", metavar="NAME|FILE", help="scenario to re-run for --snapshots")
    p.add_argument("--times", type=parse_times, metavar="T,T,...",
                   help="sim times of the snapshots [s] (default: 6 from 0 to the end)")
    p.add_argument("--dpi", type=int, help="resolution of the PNG files (default 90)")
    a = p.add_argument_group("moving picture (animation.gif)")
    a.add_argument("--animation", action="store_true",
                   help="also animation.gif: from RUN_DIR/animation.npz (fcp-launch --animation), else "
                        "rendered by a direct re-run of the run's scenario")
    a.add_argument("--animation-speed", type=_positive, default=1.0, metavar="X",
                   help="play X times faster than real time (default 1)")
    a.add_argument("--animation-window", type=_parse_window, metavar="T0:T1",
                   help="only the frames between these sim times [s]")
    a.add_argument("--animation-format", choices=("gif", "mp4"), default="gif",
                   help="gif (Pillow; default) or mp4 (needs ffmpeg on PATH)")
    p.add_argument("--config", metavar="FILE", help="parameter file for runs (default: the shipped one)")
    p.add_argument("--params", action="append", default=[], metavar="FILE",
                   help="parameter overlay laid over --config, as fcp-launch --params "
                        "(repeatable, later wins; e.g. config/paper.yaml)")
    r = p.add_argument_group("results page (--results)")
    r.add_argument("--results", action="store_true",
                   help="run the shipped families (config/families) and write docs/results.md")
    r.add_argument("--families", type=_parse_families, metavar="A,B,...",
                   help="families to run (default: every shipped family of the direct layout; one of a ROS "
                        "layout, such as faults_processes, only when named)")
    r.add_argument("--repeats", type=int, default=None, metavar="N",
                   help="perturbed repeats per cell (default: each family's)")
    r.add_argument("--duration", type=_positive, metavar="S",
                   help="sim seconds per run (default: each family's and scenario's; a quick look only)")
    r.add_argument("--layout", choices=("direct", "processes"), default="direct",
                   help="layout of the illustration runs (default direct; processes uses fcp-launch)")
    r.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="runs at a time (default: the number of cores)")
    r.add_argument("--runs-dir", metavar="DIR", help="campaigns and runs (default runs/results); re-using it resumes")
    r.add_argument("--docs", metavar="DIR", help="folder of results.md and figures/ (default docs)")
    r.add_argument("--no-illustrations", action="store_true", help="no single runs (only the campaigns)")
    r.add_argument("--no-run", action="store_true",
                   help="run no campaign: the page from the runs already in --runs-dir (a run not there "
                        "is counted as missing in its cell)")
    r.add_argument("--no-snapshots", action="store_true", help="no rendering in the stairs illustration")
    return p


def _results(args, argv: Sequence[str]) -> int:
    if args.config or args.params:
        raise ReportError("--results measures the shipped configuration; to measure another, write a family "
                          "with params: (docs/campaigns.md) and run fcp-campaign")
    docs = Path(args.docs) if args.docs else REPO / "docs"
    runs = Path(args.runs_dir) if args.runs_dir else REPO / "runs" / "results"
    families = args.families or default_families()
    for name, value in (("--jobs", args.jobs), ("--repeats", args.repeats)):
        if value is not None and value < 1:
            raise ReportError(f"{name} must be >= 1, got {value}")
    if args.layout == "processes":
        R.check_processes_layout()     # fail early, with one line, without ROS 2
    start = time.perf_counter()
    sys.stderr.write(f"{PROG}: campaigns {', '.join(families)} into {runs / 'campaigns'}\n")
    try:
        done = R.run_families(families, runs / "campaigns", jobs=args.jobs, repeats=args.repeats,
                              duration_s=args.duration, run=not args.no_run)
    except (FamilyError, ResultsError) as err:
        raise ReportError(" ".join(str(err).split())) from None
    illustrations = []
    if not args.no_illustrations:
        cfg = load_config(overrides={"sim.perturbation.seed": R.ILLUSTRATION_SEED})
        jobs = R.plan_jobs(runs / "single", duration_s=args.duration, layout=args.layout,
                           snapshots=not args.no_snapshots)
        jobs_at_once = args.jobs if args.jobs is not None else max(1, min(2, os.cpu_count() or 1))
        illustrations = R.run_all(jobs, jobs_at_once, cfg)
    wall = time.perf_counter() - start
    command = "fcp-report " + " ".join(shlex.quote(a) for a in argv)
    written = R.write_results_md(done, illustrations, docs / "results.md", docs / "figures", command=command,
                                 total_wall_s=wall)
    for f in [docs / "results.md", *written]:
        print(f)
    for run in done:
        k = sum(c["successes"] for c in run.aggregate["cells"])
        n = sum(c["n"] for c in run.aggregate["cells"])
        sys.stderr.write(f"  {run.aggregate['family']}: {k}/{n} successes over {len(run.aggregate['cells'])} "
                         f"cell(s), {run.aggregate['runs']['errors']} error(s)\n")
    sys.stderr.write(f"{PROG}: wrote {docs / 'results.md'} in {wall / 60:.1f} min\n")
    failed = [r["job"]["label"] for r in illustrations if r["error"]]
    errors = sum(run.aggregate["runs"]["errors"] for run in done)
    if failed or errors:
        sys.stderr.write(f"{PROG}: error: {errors} campaign run(s) raised; failed illustrations: "
                         f"{', '.join(failed) or 'none'}\n")
        return 1
    return 0


def _has_animation(source: str) -> bool:
    src = Path(source)
    return ((src if src.is_dir() else src.parent) / "animation.npz").is_file()


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.results:
            if args.input:
                parser.error("--results takes no input (it makes its own runs)")
            return _results(args, argv)
        if not args.input:
            parser.error("give a run folder or a bag (or --results)")
        if args.dpi is not None and not 20 <= args.dpi <= 600:
            raise ReportError(f"--dpi must be within 20..600, got {args.dpi}")
        written = make_figures(args.input, args.out, title=args.title, gait_window=args.gait_window,
                               snapshots=args.snapshots, scenario=args.scenario, times=args.times,
                               dpi=args.dpi, progress=True, config_path=args.config,
                               overlays=args.params)
        for f in written:
            print(f)
        if args.animation or _has_animation(args.input):
            anim = make_animation(args.input, args.out, speed=args.animation_speed,
                                  window=args.animation_window, fmt=args.animation_format,
                                  scenario=args.scenario, config_path=args.config, overlays=args.params,
                                  title=args.title, progress=True,
                                  warn=lambda text: sys.stderr.write(f"{PROG}: warning: {text}\n"))
            how = ""
            if anim.rerun:
                how = {True: " (re-run: the same trajectory as the recorded run)",
                       False: " (re-run: NOT the recorded run's trajectory)"}.get(anim.matches_recorded, " (re-run)")
            sys.stderr.write(f"{PROG}: {anim.path}: {anim.frames} frames of {anim.size[0]} x {anim.size[1]}, "
                             f"{anim.frame_ms} ms each, {anim.path.stat().st_size / 1e6:.2f} MB{how}\n")
            print(anim.path)
        return 0
    except ReportError as err:
        sys.stderr.write(f"{PROG}: error: {err}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write(f"{PROG}: interrupted\n")
        return 130
    except Exception as err:   # noqa: BLE001 - one line, not a traceback
        if os.environ.get("FCP_REPORT_DEBUG"):
            traceback.print_exc()
        msg = " ".join(str(err).split())
        sys.stderr.write(f"{PROG}: error: {type(err).__name__}: {msg} "
                         "(FCP_REPORT_DEBUG=1 shows the traceback)\n")
        return 1


if __name__ == "__main__":   # pragma: no cover
    sys.exit(main())
