"""``fcp-report --results``: the results page ``docs/results.md``, from campaigns.

A walking body is chaotic, so the page reports success rates over perturbed ensembles,
never one trajectory: it runs every shipped family of ``config/families/`` with
``fcp-campaign``'s machinery (resumable, in ``runs/results/campaigns/<family>/``) and
shows each family's criteria, its cells (n, successes, rate with its Wilson 95 %
interval, medians) and its success-rate figure; a family with a ``capability`` axis also
gets its capability curve (success rate against that axis, the cells with the same value
pooled) as a table and as ``figures/capability_<family>.png``.  A few single runs -- one perturbation
seed each, labelled so -- only illustrate what a run looks like (contact points, gait
diagram, paths, the stairs snapshots); they measure nothing.  The page states once the
machine, the git revision and the command that regenerates it.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import datetime as _dt
import hashlib
import importlib.util
import json
import math
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from fcp_gait_ros.core.config import flatten, load_config
from fcp_gait_ros.core.scenario import BoxTerrain, ScenarioError, load_scenario, scenario_path
from fcp_gait_ros.report.errors import ReportError
from fcp_gait_ros.report.run_figures import REPO, make_figures, quiet_pybullet_import
from fcp_gait_ros.sim.machine import machine_info
from fcp_gait_ros.sim.progress import Progress

__all__ = ["Job", "plan_jobs", "format_table", "write_scenario_copy", "run_job", "run_all", "write_results_md",
           "run_families", "machine_info", "ILLUSTRATION_SCENARIOS", "ILLUSTRATION_SEED", "LAYOUTS",
           "DOC_FIGURES", "REPO"]

#: The single runs that illustrate the page (one perturbation seed each; figures only).
ILLUSTRATION_SCENARIOS = ("flat", "turn", "stairs", "box")
ILLUSTRATION_SEED = 1
LAYOUTS = ("direct", "processes")
SNAPSHOT_SCENARIOS = ("stairs",)
SNAPSHOT_COUNT = 6
#: (run key, figure file in the run folder) -> name in docs/figures, in page order.
DOC_FIGURES = (
    ("turn", "contacts.png", "turn_contacts.png",
     "Contact points of the first legs during the turning run (Fig. 11 analogue)"),
    ("turn", "paths.png", "turn_paths.png", "Trunk paths of the turning run"),
    ("flat", "gait.png", "flat_gait.png",
     "Gait diagram of the straight run (modes of all 20 legs)"),
    ("stairs", "snapshots.png", "stairs_snapshots.png",
     "Climbing the 0.2 m stairs (Fig. 12 analogue), fixed side camera"),
    ("stairs", "paths.png", "stairs_paths.png", "Trunk paths and heights of the stairs run"),
    ("box", "paths.png", "box_paths.png", "Trunk paths and heights of the box run"),
)


@dataclass
class Job:
    """One run of the results: a scenario (rough: one seed) for a duration."""
    key: str                     # file-safe name: flat, rough-seed3, ...
    label: str                   # table name: flat, rough (seed 3)
    scenario: str                # shipped scenario name
    scenario_file: str           # the copy the run uses (run folder)
    duration_s: float
    run_dir: str
    layout: str = "direct"
    snapshot_times: list = field(default_factory=list)
    seed: int | None = None
    scenario_duration_s: float | None = None


def write_scenario_copy(src: Path, dst: Path, seed: int | None = None,
                        duration_s: float | None = None) -> Path:
    """The scenario file ``src`` with the heightfield seed and/or the duration replaced
    (commands after a shortened duration are dropped), written to ``dst``."""
    data = yaml.safe_load(Path(src).read_text())
    if seed is not None:
        if data.get("terrain", {}).get("type") != "heightfield":
            raise ReportError(f"{src}: a seed applies to heightfield terrain only")
        data["terrain"]["seed"] = int(seed)
    if duration_s is not None:
        data["duration_s"] = float(duration_s)
        data["commands"] = [c for c in data.get("commands", []) if float(c["t"]) <= duration_s]
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    header = f"# {src.name} as run by fcp-report --results"
    if seed is not None:
        header += f", heightfield seed {seed}"
    dst.write_text(header + "\n" + yaml.safe_dump(data, sort_keys=False))
    return dst


def plan_jobs(runs_dir: Path, scenarios: Sequence[str] = ILLUSTRATION_SCENARIOS,
              rough_seeds: Sequence[int] = (ILLUSTRATION_SEED,), duration_s: float | None = None,
              layout: str = "direct", snapshots: bool = True) -> list[Job]:
    jobs = []
    for name in scenarios:
        src = scenario_path(name)
        try:
            scen = load_scenario(src)
        except ScenarioError as err:
            raise ReportError(str(err)) from None
        duration = scen.duration_s if duration_s is None else float(duration_s)
        seeds = list(rough_seeds) if scen.terrain.type == "heightfield" else [None]
        for seed in seeds:
            key = name if seed is None else f"{name}-seed{seed}"
            label = name if seed is None else f"{name} (seed {seed})"
            run_dir = Path(runs_dir) / key
            copy = write_scenario_copy(src, run_dir / "scenario.yaml", seed,
                                       None if duration_s is None else duration)
            times = []
            if snapshots and name in SNAPSHOT_SCENARIOS:
                from fcp_gait_ros.report.snapshots import climb_times  # imports pybullet
                times = climb_times(duration, SNAPSHOT_COUNT)
            jobs.append(Job(key, label, name, str(copy), duration, str(run_dir), layout, times, seed,
                            scen.duration_s))
    return jobs


# --------------------------------------------------------------------------- running

def _run_direct(job: Job, cfg) -> tuple[dict, list]:
    from fcp_gait_ros.sim.run import run_scenario  # imports pybullet
    scen = load_scenario(job.scenario_file)
    ticks = int(round(job.duration_s / cfg.sim.control_dt_s))
    result = run_scenario(cfg, scen, ticks=ticks, snapshot_times=job.snapshot_times or None,
                          progress=Progress(job.duration_s, label=job.label, period_s=10.0),
                          run_dir=Path(job.run_dir))
    return result.summary, result.frames


def check_processes_layout() -> None:
    """Raise :class:`ReportError` (one line) when the processes layout cannot run here:
    fcp-launch's nodes need ROS 2's rclpy."""
    if importlib.util.find_spec("rclpy") is None:
        raise ReportError("--layout processes needs ROS 2 (rclpy), which is not installed here; run "
                          "scripts/setup.sh, or use --layout direct")


def _run_processes(job: Job, cfg) -> tuple[dict, list]:
    """The job through fcp-launch in the processes layout, as a campaign runs one
    (``campaign.launcher.run_launched``: its own ROS domain, a timeout, the launcher's
    output in ``launcher.log``); the same perturbed run as in direct."""
    # imports PyBullet (the campaign's direct comparison): only for --layout processes
    from fcp_gait_ros.campaign.launcher import run_launched
    from fcp_gait_ros.campaign.plan import SEED_KEY, RunSpec
    seed = int(cfg.sim.perturbation.seed)
    spec = RunSpec(run_id=job.key, cell={}, ensemble={}, seed=seed,
                   scenario=yaml.safe_load(Path(job.scenario_file).read_text()), scenario_source=job.scenario_file,
                   overrides={SEED_KEY: seed}, ticks=int(round(job.duration_s / cfg.sim.control_dt_s)),
                   layout="processes").as_dict()
    sys.stderr.write(f"[{job.label}] fcp-launch --layout processes (output in {job.run_dir}/launcher.log)\n")
    outcome = run_launched(spec, Path(job.run_dir).parent, run_dir=Path(job.run_dir))
    if outcome["status"] != "ok":
        last = (outcome.get("output") or "").strip().splitlines()[-1:]
        raise ReportError(f"{job.label}: {outcome['error']}" + (f"; its last line: {last[0]}" if last else ""))
    summary = outcome["summary"]
    frames = []
    if job.snapshot_times:
        from fcp_gait_ros.report.snapshots import render_snapshots  # imports pybullet
        sys.stderr.write(f"[{job.label}] snapshots: direct re-run of the scenario\n")
        res = render_snapshots(cfg, load_scenario(job.scenario_file), job.snapshot_times,
                               recorded_summary=summary,
                               progress=Progress(max(job.snapshot_times), label=job.label + " snapshots",
                                                 period_s=10.0))
        if res.matches_recorded is False:
            sys.stderr.write(f"[{job.label}] warning: the direct re-run for the snapshots differs "
                             "from the recorded run\n")
        frames = res.frames
    return summary, frames


def config_digest(cfg) -> str:
    """First 12 hex digits of the sha256 of the configuration (all parameters, sorted)."""

    text = json.dumps(flatten(cfg), sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def run_job(job: Job, cfg=None) -> dict:
    """Run one job with the configuration ``cfg`` (None: load the shipped one) and make its
    figures in its run folder; a dict for the page (never raises).  The caller loads the
    configuration once for all jobs, so that every run of a page uses the same one."""
    quiet_pybullet_import()
    out = {"job": dataclasses.asdict(job), "summary": None, "error": None, "figures": {}}
    try:
        if cfg is None:
            cfg = load_config()
        out["config_sha256"] = config_digest(cfg)
        runner = _run_processes if job.layout == "processes" else _run_direct
        summary, frames = runner(job, cfg)
        out["summary"] = summary
        figs = make_figures(job.run_dir, job.run_dir, frames=frames, title=job.label)
        out["figures"] = {Path(f).name: str(f) for f in figs}
        out["extra"] = _extra_metrics(job)
    except KeyboardInterrupt:
        raise
    except Exception as err:   # noqa: BLE001 - one failed run must not lose the others
        out["error"] = f"{type(err).__name__}: {' '.join(str(err).split())}"
        sys.stderr.write(f"[{job.label}] error: {out['error']}\n")
        if os.environ.get("FCP_REPORT_DEBUG"):
            traceback.print_exc()
    return out


def _extra_metrics(job: Job) -> dict:
    """Metrics the summary lacks: the box run's 'whole body past the box'."""
    from fcp_gait_ros.report.data import load_run_dir  # imports rosbags
    scen = load_scenario(job.scenario_file)
    extra = {}
    if isinstance(scen.terrain, BoxTerrain):
        data = load_run_dir(job.run_dir)
        far = scen.terrain.position_m[0] + scen.terrain.size_m[0] / 2.0
        if len(data.trunk_xyz):
            extra["segments_past_box"] = int((data.trunk_xyz[-1, :, 0] > far).sum())
    return extra


def _worker(args) -> dict:
    job, cfg = args
    return run_job(job, cfg)


def run_all(jobs: Sequence[Job], jobs_at_once: int = 1, cfg=None) -> list[dict]:
    """Run the jobs (longest first when in parallel); results in the order of ``jobs``."""
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i].duration_s)
    results: dict[int, dict] = {}
    if jobs_at_once <= 1 or len(jobs) <= 1:
        for i in range(len(jobs)):
            results[i] = run_job(jobs[i], cfg)
    else:
        with cf.ProcessPoolExecutor(max_workers=jobs_at_once, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(_worker, (jobs[i], cfg)): i for i in order}
            try:
                for fut in cf.as_completed(futures):
                    results[futures[fut]] = fut.result()
            except KeyboardInterrupt:
                for f in futures:
                    f.cancel()
                raise
    return [results[i] for i in range(len(jobs))]


# --------------------------------------------------------------------------- the page

def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True,
                              timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""


def git_state() -> dict:
    rev = _git("rev-parse", "--short", "HEAD").strip() or "unknown"
    dirty = [line[3:] for line in _git("status", "--porcelain", "--untracked-files=no").splitlines()
             if len(line) > 3]
    return {"revision": rev, "modified": dirty}


def _fmt(v, digits: int = 2, signed: bool = False) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)) and math.isfinite(v):
        s = f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"
        return s.replace("-", "−")
    return str(v)


def format_table(rows: Sequence[tuple[str, dict | None]]) -> str:
    """A plain-text table of (label, run summary) pairs, for a terminal (the demo)."""
    head = ("run", "sim s", "fwd m", "lat m", "heading deg", "fallen", "top", "relay p95",
            "viol", "steps", "RTF")
    lines = [head]
    for label, s in rows:
        if s is None:
            lines.append((label, "error") + ("",) * (len(head) - 2))
            continue
        lines.append((label, f"{s['sim_time_s']:.1f}", f"{s['forward_m']:+.2f}", f"{s['lateral_m']:+.2f}",
                      " ".join(f"{p['command'][0]}{p['heading_change_deg']:+.0f}" for p in s.get("phases") or []),
                      "yes" if s["fallen"] else "no",
                      "-" if s.get("segments_on_top") is None else str(s["segments_on_top"]),
                      "-" if s["relay_error_m"]["p95"] is None else f"{s['relay_error_m']['p95']:.3f}",
                      str(s["coupled_swing_violations"]),
                      f"{s['steps_per_leg']['min']}-{s['steps_per_leg']['max']}",
                      "-" if s.get("rtf") is None else f"{s['rtf']:.2f}"))
    widths = [max(len(r[i]) for r in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in lines)


def run_families(families: Sequence[str], runs_dir: Path, *, jobs: int | None = None,
                 repeats: int | None = None, duration_s: float | None = None, progress: bool = True,
                 run: bool = True) -> list:
    """Run (or resume) each family's campaign into ``runs_dir/<family>``; the FamilyRun of
    each.  ``run=False``: only aggregate what the folders hold (the rest is missing)."""
    from fcp_gait_ros.campaign.api import run_family  # imports pybullet and matplotlib
    out = []
    for name in families:
        out.append(run_family(name, Path(runs_dir) / Path(name).stem, jobs=jobs, repeats=repeats, duration_s=duration_s,
                              progress=progress, command=["fcp-report", "--results"], run=run))
    return out


def _rate(successes: int, n: int, wilson) -> str:
    if n == 0:
        return "–"
    ci = "" if wilson is None else f" [{wilson[0]:.2f}, {wilson[1]:.2f}]"
    return f"{successes}/{n} = {successes / n:.0%}{ci}"


def _bounds_text(bounds: dict, name_key: str) -> str:
    """The bounds given of one phase criterion (those not None), e.g. "turn ratio min 0.75"."""
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in bounds.items() if k != name_key and v is not None)


def _criteria_text(success: dict) -> str:
    words = {"not_fallen": "not fallen", "all_on_top": "every trunk on the top tread",
             "all_past": "every trunk past the obstacle", "end_when_met": "the run ends once it holds",
             "forward_m_min": "forward ≥ {} m", "abs_heading_change_deg_max": "|heading change| ≤ {}°",
             "abs_lateral_m_max": "|lateral| ≤ {} m"}
    parts = []
    for key, value in success.items():
        if key == "phases":
            parts += [f"phase {ph['index']}: {_bounds_text(ph, 'index')}" for ph in value]
        elif key == "commands":
            parts += [f"every {cm['command']} phase: {_bounds_text(cm, 'command')}" for cm in value]
        elif value is True and key in words:
            parts.append(words[key])
        elif value not in (None, False) and key in words:
            parts.append(words[key].format(value))
        elif value not in (None, False):
            parts.append(f"{key} {value}")
    return "; ".join(parts) or "–"


def _family_section(agg: dict, figure: str | None, capability_figure: str | None = None) -> list[str]:
    """One family: what it runs, its criteria, its cells, its figure; its capability curve."""
    from fcp_gait_ros.campaign.outputs import cells_markdown  # imports matplotlib
    table = cells_markdown(agg).splitlines()
    start = next(i for i, line in enumerate(table) if line.startswith("| "))
    end = next((i for i in range(start, len(table)) if not table[i].startswith("|")), len(table))
    lines = [f"### {agg['family']}", "", agg["description"] or "", "",
             f"Success: {_criteria_text(agg['success'])}. {agg['repeats']} perturbed repeats per cell"
             + (", pooled over " + ", ".join(f"{k} ∈ {v}" for k, v in agg["ensemble"].items())
                if agg["ensemble"] else "") + f" (`config/families/{agg['family']}.yaml`).", ""]
    lines += table[start:end] + [""]
    if figure:
        lines += [f"![{agg['family']}: success rate per cell]({figure})", ""]
    if agg.get("capability"):
        lines += _capability_section(agg, capability_figure)
    return lines


def _capability_section(agg: dict, figure: str | None) -> list[str]:
    """The family's capability curve: what a point pools, the table, the figure."""
    from fcp_gait_ros.campaign.outputs import capability_markdown, capability_pooled_text  # imports matplotlib
    cap = agg["capability"]
    pooled = capability_pooled_text(cap)
    lines = [f"#### {agg['family']}: capability", "",
             f"Success rate against {cap['label']} (`{cap['axis']}`)"
             + (f", one line per {cap['series_label']} (`{cap['series']}`)" if cap["series"] else "")
             + f". {pooled[0].upper()}{pooled[1:]}; the figure writes successes/runs at each point, "
             "its bars are the Wilson 95 % intervals.", "",
             *capability_markdown(agg), ""]
    if figure:
        lines += [f"![{agg['family']}: capability curve]({figure})", ""]
    return lines


def write_results_md(families: Sequence, illustrations: Sequence[dict], path: Path, figures_dir: Path, *,
                     command: str, total_wall_s: float, machine: dict | None = None,
                     git: dict | None = None) -> list[Path]:
    """Write the page and copy its figures into ``figures_dir``; returns the figures written.
    ``families``: the FamilyRun (or its aggregate dict) of each family; ``illustrations``:
    the results of :func:`run_job` for the single runs."""
    path, figures_dir = Path(path), Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    machine = machine or machine_info()
    git = git or git_state()
    rel = os.path.relpath(figures_dir, path.parent)
    aggs = [f if isinstance(f, dict) else f.aggregate for f in families]
    pngs = [None if isinstance(f, dict) else f.paths.get("png") for f in families]
    written: list[Path] = []
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Results", "",
        "<!-- Generated by fcp-report --results; do not edit by hand: the command below "
        "regenerates this page. -->", "",
        "The walking body is chaotic: a difference in the last bit of one number grows into a "
        "different run within seconds, so one trajectory is an anecdote. Every result here is a "
        "**success rate over perturbed runs** (`sim.perturbation.seed`: the start pose by "
        "millimetres, the heading and every motor angle by milliradians) of the shipped families in "
        "`config/families/`, with Wilson 95 % intervals; docs/campaigns.md explains the campaigns. "
        "**Every number and figure on this page is regenerated by the command below.**", "",
        "```bash", command, "```", "",
        f"Generated {now} at git revision `{git['revision']}`"
        + (f" with uncommitted changes in {', '.join('`' + m + '`' for m in git['modified'])}"
           if git["modified"] else "") + ".",
        f"Machine: {machine['cpu']}, {machine['cores']} cores"
        + (f", {machine['memory_gib']} GiB RAM" if machine.get("memory_gib") else "")
        + f"; {machine['os']}; Python {machine['python']}, PyBullet {machine['pybullet']}."
        + f" Wall time of the whole page: {total_wall_s / 60:.1f} min.", "",
        "## Success rates", "",
        "| family | cells | runs | successes (all cells) | sim time | cost per run |",
        "| --- | ---: | ---: | --- | ---: | ---: |",
    ]
    for agg in aggs:
        k = sum(c["successes"] for c in agg["cells"])
        n = sum(c["n"] for c in agg["cells"])
        cost = agg["cost"]
        per_run = cost.get("run_wall_s_median")
        runs = agg["runs"]
        done = f"{runs['done']}" + (f" of {runs['planned']}" if runs.get("missing") else "")
        lines.append(f"| [{agg['family']}](#{agg['family']}) | {len(agg['cells'])} | {done} "
                     f"| {_rate(k, n, None)} | {cost['sim_s']:g} s | "
                     + ("–" if per_run is None else f"{per_run:g} s") + " |")
    lines += ["", "Cost per run: the median wall time of one run on one core of this machine "
              "(the campaigns run two at a time)."
              + (" \"N of M\" runs: the campaign has run N of its M planned runs; the rates are of"
                 " those N (`fcp-report --results --no-run`)." if any(a["runs"].get("missing") for a in aggs)
                 else ""), ""]
    for agg, png in zip(aggs, pngs):
        figure = None
        if png and Path(png).is_file():
            dst = figures_dir / f"{agg['family']}_success.png"
            shutil.copyfile(png, dst)
            written.append(dst)
            figure = f"{rel}/{dst.name}"
        cap_figure = None
        if agg.get("capability"):
            from fcp_gait_ros.campaign.outputs import write_capability_figure  # imports matplotlib
            dst = write_capability_figure(agg, figures_dir / f"capability_{agg['family']}.png")
            written.append(dst)
            cap_figure = f"{rel}/{dst.name}"
        lines += _family_section(agg, figure, cap_figure)
    if illustrations:
        lines += ["## Single runs, for illustration", "",
                  f"One run of each scenario from perturbation seed {ILLUSTRATION_SEED}: what a run "
                  "looks like, not a result (another seed gives another trajectory; the rates above "
                  "are the results).", ""]
        by_key = {r["job"]["key"]: r for r in illustrations}
        for key, fig, name, caption in DOC_FIGURES:
            src = (by_key.get(key) or {}).get("figures", {}).get(fig)
            if src and Path(src).is_file():
                dst = figures_dir / name
                shutil.copyfile(src, dst)
                written.append(dst)
                lines += [f"### {caption} (one run)", "", f"![{caption}]({rel}/{dst.name})", ""]
        lines += ["```text", format_table([(r["job"]["label"], r["summary"]) for r in illustrations]), "```", "",
                  "Figures of any single run: `fcp-report RUN_DIR` (a run folder) or "
                  "`fcp-report BAG.mcap` (a recorded bag).", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return written
