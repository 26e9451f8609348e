"""``fcp-bench``: real-time factor, CPU time, messages and memory of each layout, against a
baseline of the former settings, and the page docs/performance.md.

    fcp-bench [--seconds 10] [--segments 10[,5,20,40]] [--layouts direct,single-process,processes]
              [--params FILE] [--param KEY:=VALUE] [--baseline-params FILE | --no-baseline]
              [--long-seconds 30] [--process-segments 12] [--scenario flat]
              [--json FILE] [--markdown FILE] [--keep DIR] [--no-physics] [--domain-id ID]
              [--pairs 3] [--record] [--quiet]

For every N of ``--segments`` it runs, back to back, the same straight walk (scenario
``flat``: forward from t = 0, ``--seconds`` of sim time; N > 12 for ``--long-seconds``)
once per layout (``direct``, ``single-process``, ``processes``, ``groups:K``; the
process layouts only up to N = ``--process-segments``), each as its own ``fcp-launch``
subprocess (``--param robot.segments:=N --tick-times ...`` and the ``--params`` /
``--param`` given), and the physics alone (:mod:`fcp_gait_ros.bench.physics`: PyBullet
with canned standing commands, every tip in contact).  A configuration whose
``sim.structure`` cannot hold N (the one-body ``chain``, N > 12) runs with ``segments``.

At N = 10 it also runs the **baseline**: the same layouts and the physics with
``--baseline-params`` laid over the same configuration (default
``config/bench-baseline.yaml``: the former settings -- the robot as one multibody, every
neighbour message after every tick), and reports the **floors** of the speed-up as ratios
of the two, measured in the same invocation, so they hold on any machine
(:data:`FLOORS`): physics-only CPU per tick, direct RTF, the ROS layouts' RTF against
direct, messages per tick, the processes layout's peak PSS; with N = 20 and 40 in
``--segments``, that N = 20 walks ``--long-seconds`` without falling in single-process, that
N = 40 runs in direct, and that the ROS part of the CPU per tick (single-process minus
direct) grows at most linearly from N = 10 to 40.

The ratio floors of speed (physics-only CPU per tick and direct RTF, candidate against
baseline; single-process and processes RTF against direct) are the **median of ``--pairs``
alternated pairs** (at N = 10, after the blocks; default 3): per round, the physics and
the direct layout of the candidate, then of the baseline, then each ROS layout of the
candidate, each ratio taken within its round, as a benchmark of two commands does. With
one pass of each, minutes apart, the physics ratio of the same two settings came out 0.81
in one invocation and 1.14 in the next on a shared 2-core VM, and single-process / direct
0.72 and 0.63; alternated pairs take the machine's drift out of each ratio, and the median
one slow run.  ``--pairs 0``: the blocks' one pass.

Per run it reports

* ``rtf``: sim time / wall time of the tick loop (the summary's), ``wall_s`` of the loop,
  ``wall_total_s`` from the launcher's start to its exit (start-up included);
* ``cpu_s``: CPU time (user + system) of every process of the run, start-up included
  (``getrusage(RUSAGE_CHILDREN)``: exact, every process is waited for);
  ``cpu_loop_s`` the part spent during the tick loop (sampled, +-0.1 s) and
  ``cpu_ms_per_tick`` = cpu_loop_s / ticks: the per-tick cost, which does not depend on
  what else the machine runs (the wall-clock figures do);
* ``messages_per_tick``: the lockstep's messages per control tick (states, commands,
  /clock, steering, and the neighbour messages and position requests the legs sent;
  the summary's ``lockstep_messages``);
* ``latency_ms`` p50 / p99 / max: from the simulator publishing a leg's LegState to its
  receiving that leg's LegCommand of the same tick (the simulator node's
  perf_counter_ns stamps, ``--tick-times``); direct layout: from reading the states to
  each controller's command;
* ``deadline_misses``; ``peak_rss_mb``: peak of the summed RSS of all the run's
  processes (sampled every 0.1 s), and ``peak_pss_mb``, the same with shared pages
  counted once (sampled every 2 s);
* ``rtf_vs_direct``: this layout's RTF / the direct layout's (the cost of
  decentralisation), and ``physics_share``: the physics' wall time per tick / this
  layout's;
* ``trajectory_sha256`` (every layout must give the same).

``--record``: each ROS layout runs a second time right after the first, as
``<layout>+record``, with ``fcp-launch --record`` (docs/bags.md); that run also gets
``bag_mb``, ``bag_mb_per_min`` (per sim minute) and ``record_overhead`` = 1 - its RTF / the
plain run's RTF (target: < 15 %).  Its trajectory must be the same too.

It prints the tables and the load average next to them (wall-clock figures are only
meaningful on an otherwise idle machine: see ``load_before`` / ``load_after``), writes
everything to ``--json`` and, with ``--markdown``, the benchmark page (machine, command,
floors, tables, scaling), generated, never edited by hand.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

from fcp_gait_ros.bench.monitor import TreeMonitor
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.options import parse_param_overrides
from fcp_gait_ros.launch.cli import group_size

# the largest N one PyBullet body can hold (the chain structure; segments takes any N)
from fcp_gait_ros.sim.model import MAX_SEGMENTS
from fcp_gait_ros.sim.ticktimes import load_latency

__all__ = ["main", "build_parser", "run_layout", "machine_info", "LAYOUTS", "FLOORS", "floors", "markdown"]

PROG = "fcp-bench"
LAYOUTS = ("direct", "single-process", "processes")        # and groups:K
#: The floors of the speed-up at N = 10 (issue "real time on a 2-core laptop"), as ratios of
#: the candidate against the baseline of the same invocation (``goal``: where noted).
FLOORS = {"physics_cpu_ratio": 0.5, "physics_cpu_ratio_goal": 0.3, "direct_rtf_ratio": 2.0,
          "single_process_vs_direct": 0.75, "processes_vs_direct": 0.6, "messages_ratio": 0.5,
          "processes_peak_pss_mb": 600.0, "n20_seconds": 30.0, "ros_part_growth_10_to_40": 4.0,
          "record_overhead": 0.15}      # recording slows the graph by less than 15 % (docs/bags.md)
DEFAULT_BASELINE = Path(__file__).resolve().parents[2] / "config" / "bench-baseline.yaml"


def _layout(text: str) -> str | None:
    if text in LAYOUTS:
        return text
    k = group_size(text)
    return None if k is None else f"groups:{k}"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0, help="sim seconds per run (default 10)")
    p.add_argument("--segments", default="10", help="comma-separated N, e.g. 5,10,20,40 (default 10)")
    p.add_argument("--layouts", default=",".join(LAYOUTS),
                   help="comma-separated, run in this order: direct, single-process, processes, groups:K "
                        "(default direct,single-process,processes)")
    p.add_argument("--params", action="append", default=[], metavar="FILE",
                   help="parameter file laid over config/fcp_gait.yaml for every run (repeatable)")
    p.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE",
                   help="one parameter override for every run (repeatable)")
    p.add_argument("--baseline-params", type=Path, default=DEFAULT_BASELINE, metavar="FILE",
                   help="the baseline's settings, laid over the candidate's (default config/bench-baseline.yaml)")
    p.add_argument("--no-baseline", action="store_true", help="no baseline runs (and no floors)")
    p.add_argument("--long-seconds", type=float, default=30.0, metavar="S",
                   help="sim seconds of the runs at N > 12 (default 30: the N = 20 floor)")
    p.add_argument("--process-segments", type=int, default=12, metavar="N",
                   help="run processes / groups layouts only up to this N (default 12)")
    p.add_argument("--scenario", default="flat", help="scenario (default flat: straight walk)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the results here")
    p.add_argument("--markdown", type=Path, default=None, metavar="FILE",
                   help="write the benchmark page here (e.g. docs/performance.md)")
    p.add_argument("--keep", type=Path, default=None, metavar="DIR",
                   help="keep the run folders here (default: a temporary folder, removed)")
    p.add_argument("--no-physics", action="store_true", help="skip the physics-only measurement")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the ROS layouts")
    p.add_argument("--sample-period", type=float, default=0.1, metavar="S",
                   help="resource sampling period (default 0.1 s)")
    p.add_argument("--startup-timeout", type=float, default=180.0, metavar="S")
    p.add_argument("--pairs", type=int, default=3, metavar="K",
                   help="rounds of alternated runs at N = 10 for the ratio floors of speed, judged by their "
                        "median (default 3; 0: the blocks' one pass)")
    p.add_argument("--record", action="store_true",
                   help="also run each ROS layout with fcp-launch --record (the recording overhead)")
    p.add_argument("--quiet", action="store_true", help="only the tables")
    return p


# --------------------------------------------------------------------------- machine

def machine_info() -> dict:
    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu_model": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}
    for dist in ("pybullet", "ros-jazzy-rclpy", "numpy"):
        try:
            info[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            info[dist] = None
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        info["git"] = rev + ("+uncommitted" if dirty else "") if rev else None
    except (OSError, subprocess.SubprocessError):
        info["git"] = None
    return info


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


# --------------------------------------------------------------------------- one run

def _param_argv(params: Sequence[str], param: Sequence[str]) -> list[str]:
    return [x for f in params for x in ("--params", str(f))] + [x for kv in param for x in ("--param", kv)]


def run_physics(segments: int, seconds: float, scenario: str, params: Sequence[str] = (),
                param: Sequence[str] = (), only: str | None = None) -> dict:
    c0 = _children_cpu()
    load = _load()
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bench.physics", "--segments", str(segments),
                           "--seconds", repr(seconds), "--scenario", scenario, *_param_argv(params, param),
                           *(["--only", only] if only else [])],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"physics-only run failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["cpu_s_process"] = round(_children_cpu() - c0, 3)
    out["load_before"], out["load_after"] = load, _load()
    return out


def run_layout(layout: str, segments: int, seconds: float, scenario: str, run_dir: Path, *,
               domain_id: int | None = None, sample_period_s: float = 0.1,
               startup_timeout_s: float = 180.0, record: Path | None = None,
               params: Sequence[str] = (), param: Sequence[str] = ()) -> dict:
    """One fcp-launch run with every measurement of the benchmark (see the module doc)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    summary_path, ticks_path = run_dir / "bench-summary.json", run_dir / "tick_times.npz"
    argv = [sys.executable, "-m", "fcp_gait_ros.launch.cli", "--layout", layout, "--scenario", scenario,
            "--duration", repr(seconds), "--quiet", "--run-dir", str(run_dir), "--summary", str(summary_path),
            "--tick-times", str(ticks_path), "--param", f"robot.segments:={segments}",
            "--startup-timeout", repr(startup_timeout_s), *_param_argv(params, param)]
    if domain_id is not None and layout != "direct":
        argv += ["--domain-id", str(domain_id)]
    if record is not None:
        argv += ["--record", str(record)]
    load = _load()
    c0 = _children_cpu()
    t0 = time.perf_counter()
    with open(run_dir / "bench-launcher.log", "wb") as log:
        t0_ns = time.perf_counter_ns()
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        mon = TreeMonitor(proc.pid, period_s=sample_period_s)
        mon.samples.append((t0_ns, 0.0))
        mon.start()
        try:
            rc = proc.wait()
        finally:
            t1_ns = time.perf_counter_ns()
            mon.stop()
    wall_total = time.perf_counter() - t0
    cpu = _children_cpu() - c0
    # the exact total at the exit closes the CPU time series
    mon.samples = [x for x in mon.samples if x[0] < t1_ns] + [(t1_ns, max(cpu, mon.samples[-1][1]))]
    result = {"layout": layout + ("+record" if record is not None else ""), "segments": segments, "exit_code": rc,
              "load_before": load, "load_after": _load(),
              "wall_total_s": round(wall_total, 3), "cpu_s": round(cpu, 3),
              "peak_rss_mb": round(mon.peak_rss / 2**20, 1), "peak_pss_mb": round(mon.peak_pss / 2**20, 1),
              "processes": mon.peak_processes, "run_dir": str(run_dir)}
    if rc != 0 or not summary_path.is_file():
        tail = (run_dir / "bench-launcher.log").read_text(errors="replace")[-3000:]
        raise RuntimeError(f"{layout} (N={segments}) failed with exit code {rc}:\n{tail}")
    s = json.loads(summary_path.read_text())
    ticks = int(s["ticks"])
    result.update({"sim_s": s["sim_time_s"], "ticks": ticks, "rtf": s["rtf"], "wall_s": s["wall_time_s"],
                   "wall_ms_per_tick": round(1e3 * s["wall_time_s"] / ticks, 3),
                   "deadline_misses": s["deadline_misses"], "trajectory_sha256": s["trajectory_sha256"],
                   "forward_m": s["forward_m"], "fallen": s["fallen"],
                   "messages_per_tick": (s.get("lockstep_messages") or {}).get("per_tick")})
    if "wall_ms_per_tick" in s:
        result["wall_ms_per_tick_split"] = s["wall_ms_per_tick"]
    if record is not None:
        size = record.stat().st_size if record.is_file() else 0
        result["bag_mb"] = round(size / 1e6, 3)
        result["bag_mb_per_min"] = round(size / 1e6 / (s["sim_time_s"] / 60.0), 3) if s["sim_time_s"] else None
    tt = load_latency(ticks_path)
    result["latency_ms"] = tt["latency_ms"] if tt else None
    cpu_loop = mon.cpu_between(tt["loop_start_ns"], tt["loop_end_ns"]) if tt else None
    result["cpu_loop_s"] = round(cpu_loop, 3) if cpu_loop is not None else None
    result["cpu_startup_s"] = round(cpu - cpu_loop, 3) if cpu_loop is not None else None
    result["cpu_ms_per_tick"] = round(1e3 * cpu_loop / ticks, 3) if cpu_loop is not None else None
    return result


# --------------------------------------------------------------------------- report

def _f(v, fmt="{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def _grid(head: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A markdown table, columns padded; the first ``left`` columns left-aligned."""
    rows = [list(head)] + [list(r) for r in rows]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = []
    for k, r in enumerate(rows):
        lines.append("| " + " | ".join(c.ljust(w) if i < left else c.rjust(w)
                                       for i, (c, w) in enumerate(zip(r, widths))) + " |")
        if k == 0:
            lines.append("| " + " | ".join("-" * w if i < left else "-" * (w - 1) + ":"
                                           for i, w in enumerate(widths)) + " |")
    return "\n".join(lines)


_RUN_HEAD = ("N", "settings", "layout", "RTF", "RTF/direct", "wall s", "CPU s", "CPU ms/tick", "msgs/tick",
             "lat p50 ms", "lat p99 ms", "misses", "peak RSS MB", "peak PSS MB", "procs", "fallen")


def _run_rows(n, label: str, block: dict) -> list[list[str]]:
    rows = []
    for r in block["runs"]:
        lat = r.get("latency_ms") or {}
        rows.append([str(n), label, f"`{r['layout']}`", _f(r["rtf"], "{:.3f}"), _f(r.get("rtf_vs_direct")),
                     _f(r["wall_s"]), _f(r["cpu_s"], "{:.1f}"), _f(r.get("cpu_ms_per_tick")),
                     _f(r.get("messages_per_tick"), "{:.1f}"), _f(lat.get("p50"), "{:.3f}"),
                     _f(lat.get("p99"), "{:.3f}"), str(r["deadline_misses"]), _f(r["peak_rss_mb"], "{:.0f}"),
                     _f(r["peak_pss_mb"], "{:.0f}"), str(r["processes"]), str(r["fallen"])])
    ph = block.get("physics")
    if ph:
        for name, part in (("physics only", "physics"), ("physics + states", "physics_and_states")):
            a = ph[part]
            rows.append([str(n), label, name, _f(a["rtf"], "{:.3f}"), "", _f(a["wall_s"]), _f(a["cpu_s"], "{:.1f}"),
                         _f(a["cpu_ms_per_tick"]), "", "", "", "", "", "", "", ""])
    return rows


def table(results: dict) -> str:
    """Every run: the candidate at each N, then the baseline."""
    rows = []
    for n, block in results["segments"].items():
        rows += _run_rows(n, "candidate", block)
    base = results.get("baseline")
    if base:
        rows += _run_rows(base["segments"], "baseline", base)
    return _grid(_RUN_HEAD, rows, left=3)


def _by_layout(block: dict | None) -> dict:
    return {r["layout"]: r for r in block["runs"]} if block else {}


def _ros_part(block: dict | None) -> float | None:
    """CPU ms per tick the ROS graph adds in one process: single-process minus direct."""
    runs = _by_layout(block)
    a, b = runs.get("single-process"), runs.get("direct")
    if a and b and a.get("cpu_ms_per_tick") is not None and b.get("cpu_ms_per_tick") is not None:
        return round(a["cpu_ms_per_tick"] - b["cpu_ms_per_tick"], 3)
    return None


def scaling_table(results: dict) -> str:
    head = ("N", "msgs/tick", "direct RTF", "single-process RTF (/ direct)", "processes RTF (/ direct)",
            "CPU ms/tick: direct / single / processes", "physics CPU ms/tick", "ROS part CPU ms/tick",
            "peak PSS MB: single / processes")
    rows = []
    for n, block in results["segments"].items():
        runs = _by_layout(block)
        d, sp, pr = runs.get("direct"), runs.get("single-process"), runs.get("processes")
        msgs = next((r.get("messages_per_tick") for r in block["runs"] if r.get("messages_per_tick")), None)

        def rtf(r):
            if r is None:
                return "-"
            return _f(r["rtf"], "{:.3f}") + (f" ({r['rtf_vs_direct']:.2f})" if r.get("rtf_vs_direct") else "")
        cpu = " / ".join(_f(r.get("cpu_ms_per_tick")) if r else "-" for r in (d, sp, pr))
        pss = " / ".join(_f(r["peak_pss_mb"], "{:.0f}") if r else "-" for r in (sp, pr))
        ph = block.get("physics")
        rows.append([str(n), _f(msgs, "{:.1f}"), _f(d["rtf"], "{:.3f}") if d else "-", rtf(sp), rtf(pr), cpu,
                     _f(ph["physics"]["cpu_ms_per_tick"]) if ph else "-", _f(_ros_part(block)), pss])
    return _grid(head, rows)


def _derive(block: dict) -> None:
    runs = _by_layout(block)
    direct = runs.get("direct")
    ph = block.get("physics")
    for r in block["runs"]:
        r["rtf_vs_direct"] = round(r["rtf"] / direct["rtf"], 3) if direct and direct["rtf"] else None
        plain = runs.get(r["layout"][:-len("+record")]) if r["layout"].endswith("+record") else None
        if plain is not None and plain["rtf"]:
            r["record_overhead"] = round(1.0 - r["rtf"] / plain["rtf"], 3)
        if ph:
            r["physics_share"] = round(ph["physics"]["wall_ms_per_tick"] / r["wall_ms_per_tick"], 3)
            if r.get("cpu_ms_per_tick"):
                r["physics_share_cpu"] = round(ph["physics"]["cpu_ms_per_tick"] / r["cpu_ms_per_tick"], 3)
    shas = {r["trajectory_sha256"] for r in block["runs"]}
    block["trajectories_identical"] = len(shas) == 1


def floors(results: dict) -> list[dict]:
    """The floors of :data:`FLOORS` from one invocation's candidate and baseline (N = 10)
    and, where the candidate ran them, N = 20 and 40."""
    out = []

    def add(what, value, target, ok, how):
        out.append({"floor": what, "value": value, "target": target,
                    "met": bool(ok) if value is not None else None, "how": how})
    segs = results["segments"]
    cand, base = segs.get("10"), results.get("baseline")
    c, b = _by_layout(cand), _by_layout(base)
    pairs = results.get("pairs") or {}
    if cand and base:
        cp, bp = cand.get("physics"), base.get("physics")
        if pairs.get("physics"):
            ratio, how = _paired(pairs["physics"], "{:.2f}", " ms")
            add("physics-only CPU per tick, candidate / baseline", ratio, FLOORS["physics_cpu_ratio"],
                ratio <= FLOORS["physics_cpu_ratio"], f"{how} (goal {FLOORS['physics_cpu_ratio_goal']})")
        elif cp and bp:
            ratio = round(cp["physics"]["cpu_ms_per_tick"] / bp["physics"]["cpu_ms_per_tick"], 3)
            add("physics-only CPU per tick, candidate / baseline", ratio, FLOORS["physics_cpu_ratio"],
                ratio <= FLOORS["physics_cpu_ratio"],
                f"{cp['physics']['cpu_ms_per_tick']:.2f} / {bp['physics']['cpu_ms_per_tick']:.2f} ms "
                f"(goal {FLOORS['physics_cpu_ratio_goal']})")
        if pairs.get("direct"):
            ratio, how = _paired(pairs["direct"], "{:.3f}", "")
            add("direct RTF, candidate / baseline", ratio, FLOORS["direct_rtf_ratio"],
                ratio >= FLOORS["direct_rtf_ratio"], how)
        elif "direct" in c and "direct" in b and b["direct"]["rtf"]:
            ratio = round(c["direct"]["rtf"] / b["direct"]["rtf"], 3)
            add("direct RTF, candidate / baseline", ratio, FLOORS["direct_rtf_ratio"],
                ratio >= FLOORS["direct_rtf_ratio"], f"{c['direct']['rtf']:.3f} / {b['direct']['rtf']:.3f}")
        msgs_c = next((r["messages_per_tick"] for r in cand["runs"] if r.get("messages_per_tick")), None)
        msgs_b = next((r["messages_per_tick"] for r in base["runs"] if r.get("messages_per_tick")), None)
        if msgs_c and msgs_b:
            ratio = round(msgs_c / msgs_b, 3)
            add("messages per tick, candidate / baseline (layouts bit-identical)", ratio, FLOORS["messages_ratio"],
                ratio <= FLOORS["messages_ratio"] and cand["trajectories_identical"],
                f"{msgs_c:.1f} / {msgs_b:.1f}; trajectories "
                f"{'identical' if cand['trajectories_identical'] else 'DIFFER'} across the layouts")
    if cand:
        for name, key in (("single-process", "single_process_vs_direct"), ("processes", "processes_vs_direct")):
            r = c.get(name)
            paired = (pairs.get("vs_direct") or {}).get(name)
            if paired:
                ratio, how = _paired(paired, "{:.3f}", "", "layout", "direct")
                add(f"{name} RTF / direct RTF", ratio, FLOORS[key], ratio >= FLOORS[key], how)
            elif r is not None and r.get("rtf_vs_direct") is not None:
                add(f"{name} RTF / direct RTF", r["rtf_vs_direct"], FLOORS[key], r["rtf_vs_direct"] >= FLOORS[key],
                    f"{r['rtf']:.3f} / {c['direct']['rtf']:.3f}")
        r = c.get("processes")
        if r is not None:
            add("processes peak PSS [MB]", r["peak_pss_mb"], FLOORS["processes_peak_pss_mb"],
                r["peak_pss_mb"] <= FLOORS["processes_peak_pss_mb"],
                f"{r['processes']} processes (peak RSS {r['peak_rss_mb']:.0f} MB)")
        for r in cand["runs"]:
            if r.get("record_overhead") is not None:
                add(f"{r['layout']} recording overhead", r["record_overhead"], FLOORS["record_overhead"],
                    r["record_overhead"] < FLOORS["record_overhead"], "1 - RTF with / without --record")
    n20 = _by_layout(segs.get("20")).get("single-process")
    if n20 is not None:
        ok = not n20["fallen"] and n20["exit_code"] == 0 and n20["sim_s"] >= FLOORS["n20_seconds"] - 1e-9
        add(f"N = 20 walks {FLOORS['n20_seconds']:g} s flat in single-process without falling", n20["sim_s"],
            FLOORS["n20_seconds"], ok, f"fallen {n20['fallen']}, forward {n20['forward_m']:.2f} m, RTF {n20['rtf']:.3f}")
    n40 = _by_layout(segs.get("40")).get("direct")
    if n40 is not None:
        add("N = 40 runs in direct", n40["sim_s"], None, n40["exit_code"] == 0,
            f"{n40['sim_s']:g} s, fallen {n40['fallen']}, forward {n40['forward_m']:.2f} m, RTF {n40['rtf']:.3f}")
    r10, r40 = _ros_part(segs.get("10")), _ros_part(segs.get("40"))
    if r10 and r40 is not None:
        growth = round(r40 / r10, 3)
        p10, p40 = (segs[n].get("physics") for n in ("10", "40"))
        phys = (f"; physics only {p10['physics']['cpu_ms_per_tick']:.2f} -> {p40['physics']['cpu_ms_per_tick']:.2f} ms"
                if p10 and p40 else "")
        add("ROS part of the CPU per tick (single-process - direct), N = 40 / N = 10", growth,
            FLOORS["ros_part_growth_10_to_40"], growth <= FLOORS["ros_part_growth_10_to_40"],
            f"{r10:.2f} -> {r40:.2f} ms per tick (linear: x 4){phys}")
    for n, block in segs.items():
        for r in block["runs"]:
            add(f"N = {n} {r['layout']} deadline misses", r["deadline_misses"], 0, r["deadline_misses"] == 0, "")
    return out


def _paired(pairs: Sequence[dict], fmt: str, unit: str, a: str = "candidate", b: str = "baseline") -> tuple[float, str]:
    """The median of the pairs' ``a`` / ``b`` ratios, and how it was measured."""
    ratios = [x[a] / x[b] for x in pairs]
    med = statistics.median
    n = len(pairs)
    how = (f"median of {n} alternated pair{'s' if n != 1 else ''} (range {min(ratios):.3f}-{max(ratios):.3f}); medians "
           f"{fmt.format(med(x[a] for x in pairs))} / {fmt.format(med(x[b] for x in pairs))}{unit}")
    return round(med(ratios), 3), how


def floors_table(results: dict) -> str:
    rows = []
    for t in results["floors"]:
        if t["floor"].endswith("deadline misses") and t["met"]:
            continue
        v = t["value"]
        rows.append([t["floor"], "-" if v is None else (f"{v:g}" if isinstance(v, (int, float)) else str(v)),
                     "-" if t["target"] is None else f"{t['target']:g}",
                     {True: "**met**", False: "**not met**", None: "-"}[t["met"]], t["how"]])
    misses = [t for t in results["floors"] if t["floor"].endswith("deadline misses")]
    if misses and all(t["met"] for t in misses):
        rows.append(["no deadline misses (every run)", "0", "0", "**met**", f"{len(misses)} runs"])
    return _grid(("floor", "measured", "target", "", "how"), rows)


def machine_table(m: dict) -> str:
    rows = [["CPU", f"{m.get('cpu_model')} ({m.get('cores')} cores)"], ["RAM", m.get("ram") or "-"],
            ["OS", m.get("platform") or "-"], ["Python", m.get("python") or "-"],
            ["PyBullet", m.get("pybullet") or "-"], ["rclpy (ROS 2 Jazzy wheels)", m.get("ros-jazzy-rclpy") or "-"],
            ["numpy", m.get("numpy") or "-"], ["commit", m.get("git") or "-"]]
    return _grid(("", ""), rows)


def _loads(results: dict) -> str:
    items = []
    for n, block in results["segments"].items():
        for r in block["runs"]:
            items.append(f"N={n} {r['layout']} {'/'.join(map(str, r['load_before']))}")
    base = results.get("baseline")
    if base:
        items += [f"baseline {r['layout']} {'/'.join(map(str, r['load_before']))}" for r in base["runs"]]
    return "; ".join(items)


def markdown(results: dict) -> str:
    """The benchmark page (docs/performance.md): generated from one invocation's results."""
    m = results["machine"]
    base = results.get("baseline")
    lines = ["# Performance: real-time factor, CPU, messages, memory and scaling", "",
             f"*Generated by `{results['command']}` on {results['started']} "
             f"({results['finished']}); do not edit by hand: run the command again.*", "",
             "What the simulator and the node graph cost, per layout, measured by `fcp-bench` "
             "(`fcp_gait_ros/bench/cli.py`, whose module docstring defines every column). Each run is one "
             f"`fcp-launch` subprocess walking scenario `{results['scenario']}` straight ahead for "
             f"{results['seconds']:g} s of sim time (N > 12: {results['long_seconds']:g} s); *physics only* is "
             "PyBullet alone with every tip in contact (`fcp_gait_ros/bench/physics.py`). Where a tick's time "
             "goes, what bounds each floor and the levers tried: [speed.md](speed.md).", ""]
    if base:
        lines += [f"The **baseline** runs the same at N = {base['segments']} with `{results['baseline_params']}` "
                  "laid over the same configuration: the former settings, restored by their named settings "
                  "(that file says which). The floors are ratios of the two from "
                  "this one invocation, so they hold on any machine."
                  + (" The ratio floors of speed (physics only, direct RTF, the ROS layouts against direct) are "
                     "the median of alternated pairs at N = 10, run after the blocks (`--pairs`), each pair's "
                     "ratio on its own."
                     if results.get("pairs") else ""), ""]
    lines += ["## Machine", "", machine_table(m), "",
              "Wall-clock figures (RTF, latency) depend on what else the machine runs: the load average "
              "(1, 5, 15 min) before each run was " + _loads(results) + f"; at the end "
              f"{'/'.join(map(str, results['load_end']))}. `CPU ms/tick` counts the CPU time of every process of a "
              "run during its tick loop and does not depend on the load.", "",
              "## Floors", "", floors_table(results), "",
              "## Every run", "", table(results), ""]
    for n, block in results["segments"].items():
        if not block["trajectories_identical"]:
            lines.append(f"**N = {n}: the layouts gave different trajectories.**")
    shas = [f"N = {n}: `{block['runs'][0]['trajectory_sha256'][:16]}`" for n, block in results["segments"].items()
            if block["runs"] and block["trajectories_identical"]]
    if shas:
        lines += ["Every layout gave the same trajectory at each N (`trajectory_sha256`): " + ", ".join(shas) + ".", ""]
    if len(results["segments"]) > 1:
        lines += ["## Scaling with N", "", scaling_table(results), "",
                  "*ROS part*: single-process CPU per tick minus direct's, what the graph adds to the same work in "
                  "one process; *physics*: the physics-only run's. The process layouts run up to N = "
                  f"{results['process_segments']}.", ""]
    lines += ["## How to reproduce", "", "```bash", results["command"], "```", ""]
    return "\n".join(lines)


def _ram() -> str | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                return f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    return None


def _run_block(n: int, layouts: Sequence[str], seconds: float, args, root: Path, label: str, params, param,
               err) -> dict:
    block = {"runs": [], "seconds": seconds, "params": list(params), "param": list(param)}
    if not args.no_physics:
        if not args.quiet:
            print(f"{PROG}: {label} N={n}: physics only ...", file=err, flush=True)
        block["physics"] = run_physics(n, min(seconds, args.seconds), args.scenario, params, param)
    plan = [(layout, False) for layout in layouts]
    if args.record:
        plan = [x for layout in layouts for x in ([(layout, False)] + ([(layout, True)] if layout != "direct" else []))]
    for layout, record in plan:
        tag = layout + ("+record" if record else "")
        if not args.quiet:
            print(f"{PROG}: {label} N={n}: {tag} (load {' '.join(map(str, _load()))}) ...", file=err, flush=True)
        run_dir = root / f"{label}-N{n}-{tag.replace(':', '')}"
        r = run_layout(layout, n, seconds, args.scenario, run_dir, domain_id=args.domain_id,
                       sample_period_s=args.sample_period, startup_timeout_s=args.startup_timeout,
                       record=run_dir / "bench.mcap" if record else None, params=params, param=param)
        block["runs"].append(r)
        if not args.quiet:
            lat = r["latency_ms"] or {}
            print(f"{PROG}:   RTF {r['rtf']}, CPU {r['cpu_s']} s ({r['cpu_ms_per_tick']} ms/tick in the loop), "
                  f"{r['messages_per_tick']} msgs/tick, latency p50 {lat.get('p50')} ms, peak PSS "
                  f"{r['peak_pss_mb']} MB, trajectory {r['trajectory_sha256'][:16]}"
                  + (f", bag {r['bag_mb']} MB" if record else ""), file=err, flush=True)
    _derive(block)
    return block


def _run_pairs(args, root: Path, layouts: Sequence[str], err) -> dict:
    """``--pairs`` rounds at N = 10, after the blocks: the physics alone and the direct
    layout, candidate then baseline, and then each ROS layout of the candidate's block
    (single-process, processes) once, judged against the candidate's direct run of the
    same round: what the ratio floors take their median of."""
    n, out = 10, {"physics": [], "direct": [], "vs_direct": {}}
    settings = (("candidate", list(args.params)), ("baseline", list(args.params) + [str(args.baseline_params)]))
    ros = [x for x in layouts if x in ("single-process", "processes") and n <= args.process_segments]

    def say(k, label, what):
        if not args.quiet:
            print(f"{PROG}: pair {k + 1}/{args.pairs}: {label} N={n}: {what} ...", file=err, flush=True)

    def rtf_of(k, label, layout, params):          # one run of any layout: its RTF
        say(k, label, layout)
        return run_layout(layout, n, args.seconds, args.scenario, root / f"pair{k + 1}-{label}-{layout}",
                          domain_id=args.domain_id, startup_timeout_s=args.startup_timeout, params=params,
                          param=args.param)["rtf"]
    for k in range(args.pairs):
        if not args.no_physics:
            pair = {}
            for label, params in settings:
                say(k, label, "physics only")
                ph = run_physics(n, args.seconds, args.scenario, params, args.param, only="physics")
                pair[label] = ph["physics"]["cpu_ms_per_tick"]
            out["physics"].append(pair)
        if "direct" in layouts:
            pair = {label: rtf_of(k, label, "direct", params) for label, params in settings}
            out["direct"].append(pair)
            for layout in ros:
                out["vs_direct"].setdefault(layout, []).append(
                    {"layout": rtf_of(k, "candidate", layout, settings[0][1]), "direct": pair["candidate"]})
    return out


def _structure_of(params, param) -> str:
    return load_config(overlays=params, overrides=parse_param_overrides(param)).sim.structure


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    err = sys.stderr
    try:
        segments = [int(x) for x in args.segments.split(",") if x.strip()]
    except ValueError:
        print(f"{PROG}: error: --segments takes comma-separated integers", file=err)
        return 2
    layouts = [x.strip() for x in args.layouts.split(",") if x.strip()]
    bad = [x for x in layouts if _layout(x) is None]
    if bad or not layouts:
        print(f"{PROG}: error: unknown layout {bad[0] if bad else '(none)'}; choose from {', '.join(LAYOUTS)}, "
              "groups:K", file=err)
        return 2
    if not segments or min(segments) < 2:
        print(f"{PROG}: error: --segments must be integers >= 2", file=err)
        return 2
    if args.pairs < 0:
        print(f"{PROG}: error: --pairs must be >= 0", file=err)
        return 2
    if not args.seconds > 0 or not args.long_seconds > 0:
        print(f"{PROG}: error: --seconds and --long-seconds must be > 0", file=err)
        return 2
    for f in list(args.params) + ([] if args.no_baseline else [args.baseline_params]):
        if not Path(f).is_file():
            print(f"{PROG}: error: no such parameter file: {f}", file=err)
            return 2
    try:
        structure = _structure_of(args.params, args.param)
    except Exception as exc:              # a bad key or value: the config's own message
        print(f"{PROG}: error: {exc}", file=err)
        return 2
    results = {"command": " ".join([PROG] + list(sys.argv[1:] if argv is None else argv)),
               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "machine": {**machine_info(), "ram": _ram()},
               "scenario": args.scenario, "seconds": args.seconds, "long_seconds": args.long_seconds,
               "layouts": layouts, "process_segments": args.process_segments, "params": list(args.params),
               "param": list(args.param), "structure": structure,
               "baseline_params": None if args.no_baseline else str(args.baseline_params),
               "segments": {}, "baseline": None}
    tmp = None
    root = args.keep
    if root is None:
        tmp = tempfile.TemporaryDirectory(prefix="fcp-bench-")
        root = Path(tmp.name)
    try:
        for n in segments:
            param = list(args.param)
            if structure == "chain" and n > MAX_SEGMENTS:
                param.append("sim.structure:=segments")     # one body holds N <= 12 only
            mine = [x for x in layouts if x in ("direct", "single-process") or n <= args.process_segments]
            seconds = args.seconds if n <= MAX_SEGMENTS else args.long_seconds
            results["segments"][str(n)] = _run_block(n, mine, seconds, args, root, "candidate", args.params, param,
                                                     err)
        if not args.no_baseline:
            n = 10
            block = _run_block(n, [x for x in layouts if n <= args.process_segments or x in ("direct", "single-process")],
                               args.seconds, args, root,
                               "baseline", list(args.params) + [str(args.baseline_params)], list(args.param), err)
            block["segments"] = n
            results["baseline"] = block
            if args.pairs:
                results["pairs"] = _run_pairs(args, root, layouts, err)
    except RuntimeError as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return 1
    finally:
        if tmp is not None:
            tmp.cleanup()
    results["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    results["load_end"] = _load()
    results["floors"] = floors(results)
    print(table(results))
    print()
    if len(results["segments"]) > 1:
        print(scaling_table(results))
        print()
    print(floors_table(results))
    print(f"load average (1, 5, 15 min) before the runs: {_loads(results)}; at the end "
          f"{'/'.join(map(str, results['load_end']))}; {results['machine']['cores']} cores, "
          f"{results['machine']['cpu_model']}")
    for n, block in results["segments"].items():
        print(f"N={n}: " + ("trajectories identical" if block["trajectories_identical"] else "TRAJECTORIES DIFFER"))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"{PROG}: results in {args.json}", file=err)
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(results))
        print(f"{PROG}: page in {args.markdown}", file=err)
    same = all(b["trajectories_identical"] for b in results["segments"].values())
    return 0 if same and (results["baseline"] is None or results["baseline"]["trajectories_identical"]) else 1


if __name__ == "__main__":
    sys.exit(main())
