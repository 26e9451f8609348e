"""``fcp-report --results``: run every shipped scenario and write ``docs/results.md``.

Runs (layout ``direct`` by default: the ROS-free lockstep loop, as fast as the machine
allows, ``--jobs`` runs at a time) flat, turn, stairs, rough with five heightfield seeds
and box, each for its scenario's duration (or ``--duration S``).  Every run gets a run
folder (``runs/results/<run>/``: the exact scenario file it ran, ``summary.json``,
``history.npz`` and its figures); the stairs run also renders snapshots while it runs.
Then ``docs/results.md`` gets the table of measured metrics, the floors (the minimum
each scenario must reach) checked against them, the figures (copied to
``docs/figures/``), the machine, and the command that regenerates the page.

``--layout processes`` runs each scenario with ``fcp-launch --layout processes
--scenario FILE --run-dir DIR`` (the launcher writes the same run folder); snapshots then
come from a direct re-run of the same scenario (the layouts are bit-identical).
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from fcp_gait_ros.report.errors import ReportError
from fcp_gait_ros.report.run_figures import REPO, make_figures, quiet_pybullet_import

__all__ = ["Job", "plan_jobs", "format_table", "write_scenario_copy", "run_job", "run_all", "write_results_md",
           "machine_info", "DEFAULT_SCENARIOS", "DEFAULT_ROUGH_SEEDS", "LAYOUTS", "DOC_FIGURES",
           "floor_checks", "REPO"]

DEFAULT_SCENARIOS = ("flat", "turn", "stairs", "rough", "box")
DEFAULT_ROUGH_SEEDS = (1, 2, 3, 4, 5)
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
    params_file: str | None = None        # processes layout: --params for fcp-launch
    overlay_files: tuple = ()                # ... and the overlays laid over it, in order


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


def plan_jobs(runs_dir: Path, scenarios: Sequence[str] = DEFAULT_SCENARIOS,
              rough_seeds: Sequence[int] = DEFAULT_ROUGH_SEEDS, duration_s: float | None = None,
              layout: str = "direct", snapshots: bool = True,
              params_file: str | None = None, overlay_files: Sequence[str] = ()) -> list[Job]:
    from fcp_gait_ros.core.scenario import ScenarioError, load_scenario, scenario_path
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
                from fcp_gait_ros.report.snapshots import climb_times
                times = climb_times(duration, SNAPSHOT_COUNT)
            jobs.append(Job(key, label, name, str(copy), duration, str(run_dir), layout, times, seed,
                            scen.duration_s, params_file, tuple(overlay_files)))
    return jobs


# --------------------------------------------------------------------------- running

def _run_direct(job: Job, cfg) -> tuple[dict, list]:
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.sim.progress import Progress
    from fcp_gait_ros.sim.run import run_scenario
    scen = load_scenario(job.scenario_file)
    ticks = int(round(job.duration_s / cfg.sim.control_dt_s))
    result = run_scenario(cfg, scen, ticks=ticks, snapshot_times=job.snapshot_times or None,
                          progress=Progress(job.duration_s, label=job.label, period_s=10.0),
                          run_dir=Path(job.run_dir))
    return result.summary, result.frames


def _launcher_command() -> list[str]:
    exe = Path(sys.executable).parent / "fcp-launch"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("fcp-launch")
    if found:
        return [found]
    import importlib.util
    try:
        if importlib.util.find_spec("fcp_gait_ros.launch.cli") is not None:
            return [sys.executable, "-c",
                    "import sys; from fcp_gait_ros.launch.cli import main; sys.exit(main())"]
    except ImportError:
        pass
    raise ReportError("--layout processes needs the launcher (fcp-launch), which is not installed "
                      "yet; use --layout direct")


def _run_processes(job: Job, cfg) -> tuple[dict, list]:
    cmd = _launcher_command() + ["--layout", "processes", "--scenario", job.scenario_file,
                                 "--run-dir", job.run_dir]
    if job.params_file:
        cmd += ["--params", job.params_file]
    for overlay in job.overlay_files:
        cmd += ["--params", overlay]
    sys.stderr.write(f"[{job.label}] {' '.join(shlex.quote(c) for c in cmd)}\n")
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL)
    summary_path = Path(job.run_dir) / "summary.json"
    if proc.returncode != 0 or not summary_path.is_file():
        raise ReportError(f"fcp-launch failed for {job.label} (exit {proc.returncode})")
    summary = json.loads(summary_path.read_text())
    frames = []
    if job.snapshot_times:
        from fcp_gait_ros.core.scenario import load_scenario
        from fcp_gait_ros.report.snapshots import render_snapshots
        sys.stderr.write(f"[{job.label}] snapshots: direct re-run of the scenario\n")
        from fcp_gait_ros.sim.progress import Progress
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
    import hashlib

    from fcp_gait_ros.core.config import flatten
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
            from fcp_gait_ros.core.config import load_config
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
    from fcp_gait_ros.core.scenario import BoxTerrain, load_scenario
    from fcp_gait_ros.report.data import load_run_dir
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
        import concurrent.futures as cf
        import multiprocessing as mp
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

def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except (OSError, ValueError):
        pass
    try:
        from importlib.metadata import version
        pyb = version("pybullet")
    except Exception:   # noqa: BLE001
        pyb = "?"
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem,
            "os": platform.platform(), "python": platform.python_version(), "pybullet": pyb,
            "load_average": [round(v, 2) for v in os.getloadavg()] if hasattr(os, "getloadavg") else None}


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


def _phases_text(summary: dict) -> str:
    parts = []
    for ph in summary.get("phases") or []:
        parts.append(f"{ph['command']} {_fmt(ph.get('heading_change_deg'), 1, True)}°")
    return "<br>".join(parts) if parts else "–"


def _phase(summary: dict, command: str) -> list[dict]:
    return [p for p in summary.get("phases") or [] if p["command"] == command]


def floor_checks(results: Sequence[dict]) -> list[tuple[str, str, str, bool | None]]:
    """(floor, run, measured, passed) for the floors of the results page; passed None: not measurable
    (a run shorter than the floor's duration, or a failed run)."""
    rows = []
    by = {}
    for r in results:
        by.setdefault(r["job"]["scenario"], []).append(r)

    def ok(r, need_s):
        s = r["summary"]
        return s is not None and s["sim_time_s"] + 1e-6 >= need_s

    for r in by.get("flat", []):
        s, label = r["summary"], r["job"]["label"]
        if not ok(r, 30.0):
            rows.append(("flat, 30 s: forward ≥ 3.0 m, \\|lateral\\| ≤ 0.5 m, not fallen, every leg "
                         "stepping, 0 coupled-swing violations, relay p95 ≤ 0.05 m", label,
                         "run shorter than 30 s" if s else r["error"] or "no result", None))
            continue
        p95 = s["relay_error_m"]["p95"]
        checks = [("forward ≥ 3.0 m", s["forward_m"] >= 3.0, f"{_fmt(s['forward_m'])} m"),
                  ("\\|lateral\\| ≤ 0.5 m", abs(s["lateral_m"]) <= 0.5, f"{_fmt(s['lateral_m'], 2, True)} m"),
                  ("not fallen", not s["fallen"], "fallen" if s["fallen"] else "standing"),
                  ("every leg stepping", s["steps_per_leg"]["min"] >= 1,
                   f"fewest steps of a leg: {s['steps_per_leg']['min']}"),
                  ("0 coupled-swing violations", s["coupled_swing_violations"] == 0,
                   str(s["coupled_swing_violations"])),
                  ("relay p95 ≤ 0.05 m", p95 is not None and p95 <= 0.05,
                   "–" if p95 is None else f"{p95:.3f} m")]
        for name, passed, measured in checks:
            rows.append((f"flat, 30 s: {name}", label, measured, bool(passed)))
    for r in by.get("turn", []):
        s, label = r["summary"], r["job"]["label"]
        if s is None:
            rows.append(("turn: heading change", label, r["error"] or "no result", None))
            continue
        for cmd, sign in (("left", 1), ("right", -1)):
            phases = _phase(s, cmd)
            name = f"turn: heading change {'≥ +30°' if sign > 0 else '≤ −30°'} during '{cmd}'"
            if not phases:
                rows.append((name, label, f"no '{cmd}' phase in the run", None))
                continue
            h = phases[0]["heading_change_deg"]
            full = ok(r, 60.0)
            rows.append((name, label, f"{_fmt(h, 1, True)}°" + ("" if full else " (shortened run)"),
                         (h >= 30.0 if sign > 0 else h <= -30.0) if full else None))
    for r in by.get("stairs", []):
        s, label = r["summary"], r["job"]["label"]
        name = "stairs: all N trunks above the top tread within 120 s, not fallen"
        if s is None:
            rows.append((name, label, r["error"] or "no result", None))
            continue
        n, top = s["segments"], s.get("segments_on_top")
        when = s.get("all_on_top_at_s")
        measured = (f"{top}/{n} on top at most" + (f" (all at t = {when:.1f} s)" if when is not None else "")
                    + f", {'fallen' if s['fallen'] else 'standing'}")
        passed = (top == n and not s["fallen"]) if (ok(r, 120.0) or top == n) else None
        rows.append((name, label, measured, passed))
    for r in by.get("rough", []):
        s, label = r["summary"], r["job"]["label"]
        name = "rough: forward ≥ 2.0 m in 30 s, not fallen"
        if not ok(r, 30.0):
            rows.append((name, label, "run shorter than 30 s" if s else r["error"] or "no result", None))
            continue
        rows.append((name, label, f"{s['forward_m']:.2f} m, {'fallen' if s['fallen'] else 'standing'}",
                     s["forward_m"] >= 2.0 and not s["fallen"]))
    for r in by.get("box", []):
        s, label = r["summary"], r["job"]["label"]
        name = "box: the whole body gets over the 0.15 m box"
        if s is None:
            rows.append((name, label, r["error"] or "no result", None))
            continue
        past = (r.get("extra") or {}).get("segments_past_box")
        done = past is not None and past == s["segments"] and not s["fallen"]
        full = ok(r, float(r["job"].get("scenario_duration_s") or r["job"]["duration_s"]))
        rows.append((name, label, f"{past}/{s['segments']} trunks past the box, "
                                  f"{'fallen' if s['fallen'] else 'standing'}"
                                  + ("" if full else " (shortened run)"),
                     None if past is None or (not done and not full) else done))
    return rows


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


def write_results_md(results: Sequence[dict], path: Path, figures_dir: Path, *, command: str,
                     layout: str, total_wall_s: float, machine: dict | None = None,
                     git: dict | None = None, config: str | None = None) -> list[Path]:
    """Write the page and copy its figures into ``figures_dir``; returns the figures written."""
    path, figures_dir = Path(path), Path(figures_dir)
    machine = machine or machine_info()
    git = git or git_state()
    by_key = {r["job"]["key"]: r for r in results}
    copied: list[tuple[Path, str]] = []
    for key, fig, name, caption in DOC_FIGURES:
        r = by_key.get(key)
        src = (r or {}).get("figures", {}).get(fig)
        if src and Path(src).is_file():
            dst = figures_dir / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            copied.append((dst, caption))
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Results",
        "",
        "<!-- Generated by fcp-report --results; do not edit by hand: the command below "
        "regenerates this page. -->",
        "",
        "Measured by running every shipped scenario (`config/scenarios/*.yaml`; rough with "
        "several heightfield seeds) headless, in the "
        f"`{layout}` layout, each for its scenario's duration unless stated. **Every number and "
        "figure on this page is regenerated by the command below**; nothing is typed in by hand.",
        "",
        "```bash",
        command,
        "```",
        "",
        f"Generated {now} at git revision `{git['revision']}`"
        + (f" with uncommitted changes in {', '.join('`' + m + '`' for m in git['modified'])}"
           if git["modified"] else "") + ".",
        f"Machine: {machine['cpu']}, {machine['cores']} cores"
        + (f", {machine['memory_gib']} GiB RAM" if machine.get("memory_gib") else "")
        + f"; {machine['os']}; Python {machine['python']}, PyBullet {machine['pybullet']}"
        + (f"; load average at the end {machine['load_average']}" if machine.get("load_average") else "")
        + f". Wall time of the whole page: {total_wall_s / 60:.1f} min.",
        *([f"Configuration: {config}."] if config else []),
        "",
        "## Measured metrics",
        "",
        "| run | sim [s] | forward [m] | lateral [m] | heading change per phase | fallen | "
        "segments on top | relay error p95 [m] | coupled-swing violations | steps per leg (min–max) "
        "| deadlock | RTF |",
        "| --- | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for r in results:
        s, label = r["summary"], r["job"]["label"]
        if s is None:
            lines.append(f"| {label} | – | – | – | – | error: {r['error']} | – | – | – | – | – | – |")
            continue
        fallen = "no" if not s["fallen"] else f"yes ({s.get('fallen_reason') or 'fallen'})"
        steps = s["steps_per_leg"]
        lines.append(
            f"| {label} | {_fmt(s['sim_time_s'], 1)} | {_fmt(s['forward_m'], 2, True)} | "
            f"{_fmt(s['lateral_m'], 2, True)} | {_phases_text(s)} | {fallen} | "
            f"{_fmt(s.get('segments_on_top'), 0)} | {_fmt(s['relay_error_m']['p95'], 3)} | "
            f"{s['coupled_swing_violations']} | {steps['min']}–{steps['max']} | "
            f"{_fmt(s.get('deadlock'))} | {_fmt(s.get('rtf'), 2)} |")
    lines += [
        "",
        "Columns: forward / lateral displacement of the head trunk in its initial heading "
        "frame; heading change of the head per teleop phase (positive = left); *segments on "
        "top*: stairs only, the most trunks at once whose centre is over the top tread and "
        "above it during the run; relay "
        "error: distance between a landing tip and its fore leg's contact point moved 2R "
        "backward, over all landings of legs 2..N; coupled-swing violations: ticks in which "
        "both legs of a segment swing; RTF: sim time / wall time of the run (several runs "
        "shared the machine when `--jobs` > 1).",
        "",
        "## Floors: the minimum each scenario must reach",
        "",
        "| floor | run | measured | holds |",
        "| --- | --- | --- | --- |",
    ]
    for name, label, measured, passed in floor_checks(results):
        mark = "–" if passed is None else ("yes" if passed else "**no**")
        lines.append(f"| {name} | {label} | {measured} | {mark} |")
    lines += ["", "The floors are set for the default `processes` layout; the layout of this "
              f"page is `{layout}` (the layouts give bit-identical trajectories).", ""]
    if copied:
        lines += ["## Figures", ""]
        rel = os.path.relpath(figures_dir, path.parent)
        for dst, caption in copied:
            lines += [f"### {caption}", "", f"![{caption}]({rel}/{dst.name})", ""]
        lines += ["Figures of any single run: `fcp-report RUN_DIR` (a run folder) or "
                  "`fcp-report BAG.mcap` (a recorded bag).", ""]
    lines += ["## Run summaries", ""]
    for r in results:
        if r["summary"] is None:
            continue
        lines += [f"<details><summary>{r['job']['label']}</summary>", "", "```json",
                  json.dumps(r["summary"], indent=1), "```", "", "</details>", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return [d for d, _ in copied]
