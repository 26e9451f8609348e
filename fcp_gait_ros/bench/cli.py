"""``fcp-bench``: real-time factor, tick latency, CPU time and memory of each layout.

    fcp-bench [--seconds 10] [--segments 10[,5,8,12]] [--layouts direct,single-process,processes]
              [--scenario flat] [--json FILE] [--keep DIR] [--no-physics] [--domain-id ID]
              [--record]

For every N of ``--segments`` it runs, back to back, the same straight walk (scenario
``flat``: forward from t = 0, ``--seconds`` of sim time) once per layout, each as its own
``fcp-launch`` subprocess (``--param robot.segments:=N --tick-times ...``), and the
physics alone (:mod:`fcp_gait_ros.bench.physics`: PyBullet with canned standing
commands).  Per run it reports

* ``rtf``: sim time / wall time of the tick loop (the summary's), ``wall_s`` of the loop,
  ``wall_total_s`` from the launcher's start to its exit (start-up included);
* ``cpu_s``: CPU time (user + system) of every process of the run, start-up included
  (``getrusage(RUSAGE_CHILDREN)``: exact, every process is waited for);
  ``cpu_loop_s`` the part spent during the tick loop (sampled, +-0.1 s) and
  ``cpu_ms_per_tick`` = cpu_loop_s / ticks: the per-tick cost, which does not depend on
  what else the machine runs (the wall-clock figures do);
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

It prints a table and the load average next to it (wall-clock figures are only
meaningful on an otherwise idle machine: see ``load_before`` / ``load_after``), and
writes everything to ``--json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the largest N PyBullet can simulate: one body of 10N - 2 links, fewer than 128 allowed
from fcp_gait_ros.sim.model import MAX_SEGMENTS

__all__ = ["main", "build_parser", "run_layout", "machine_info", "LAYOUTS", "TARGETS"]

PROG = "fcp-bench"
LAYOUTS = ("direct", "single-process", "processes")
#: the benchmark's targets for N = 10 on a 2-core machine (docs/performance.md)
TARGETS = {"processes_rtf": 1.0, "single_process_rtf": 2.0, "ros_vs_direct": 0.5,
           "processes_peak_rss_mb": 1536.0, "single_process_peak_rss_mb": 400.0, "deadline_misses": 0,
           "record_overhead": 0.15}     # recording slows the graph by less than 15 % (docs/bags.md)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0, help="sim seconds per run (default 10)")
    p.add_argument("--segments", default="10", help=f"comma-separated N, e.g. 5,8,10,12 (default 10; 2..{MAX_SEGMENTS}: "
                        "PyBullet's 128-link limit per body)")
    p.add_argument("--layouts", default=",".join(LAYOUTS),
                   help="comma-separated, run in this order (default direct,single-process,processes)")
    p.add_argument("--scenario", default="flat", help="scenario (default flat: straight walk)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the results here")
    p.add_argument("--keep", type=Path, default=None, metavar="DIR",
                   help="keep the run folders here (default: a temporary folder, removed)")
    p.add_argument("--no-physics", action="store_true", help="skip the physics-only measurement")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the ROS layouts")
    p.add_argument("--sample-period", type=float, default=0.1, metavar="S",
                   help="resource sampling period (default 0.1 s)")
    p.add_argument("--startup-timeout", type=float, default=180.0, metavar="S")
    p.add_argument("--record", action="store_true",
                   help="also run each ROS layout with fcp-launch --record (the recording overhead)")
    p.add_argument("--quiet", action="store_true", help="only the table")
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
    from importlib import metadata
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

def run_physics(segments: int, seconds: float, scenario: str) -> dict:
    c0 = _children_cpu()
    load = _load()
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bench.physics", "--segments", str(segments),
                           "--seconds", repr(seconds), "--scenario", scenario],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"physics-only run failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["cpu_s_process"] = round(_children_cpu() - c0, 3)
    out["load_before"], out["load_after"] = load, _load()
    return out


def run_layout(layout: str, segments: int, seconds: float, scenario: str, run_dir: Path, *,
               domain_id: int | None = None, sample_period_s: float = 0.1,
               startup_timeout_s: float = 180.0, record: Path | None = None) -> dict:
    """One fcp-launch run with every measurement of the benchmark (see the module doc)."""
    from fcp_gait_ros.bench.monitor import TreeMonitor
    from fcp_gait_ros.sim.ticktimes import load_latency
    run_dir.mkdir(parents=True, exist_ok=True)
    summary_path, ticks_path = run_dir / "bench-summary.json", run_dir / "tick_times.npz"
    argv = [sys.executable, "-m", "fcp_gait_ros.launch.cli", "--layout", layout, "--scenario", scenario,
            "--duration", repr(seconds), "--quiet", "--run-dir", str(run_dir), "--summary", str(summary_path),
            "--tick-times", str(ticks_path), "--param", f"robot.segments:={segments}",
            "--startup-timeout", repr(startup_timeout_s)]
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
                   "forward_m": s["forward_m"], "fallen": s["fallen"]})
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


def table(results: dict) -> str:
    head = ("N", "layout", "RTF", "RTF/direct", "wall s", "CPU s", "CPU ms/tick", "lat p50 ms", "lat p99 ms",
            "misses", "peak RSS MB", "peak PSS MB")
    rows = [head]
    for n, block in results["segments"].items():
        for r in block["runs"]:
            lat = r.get("latency_ms") or {}
            rows.append((str(n), r["layout"], _f(r["rtf"], "{:.3f}"), _f(r.get("rtf_vs_direct")),
                         _f(r["wall_s"]), _f(r["cpu_s"], "{:.1f}"), _f(r.get("cpu_ms_per_tick")),
                         _f(lat.get("p50"), "{:.3f}"), _f(lat.get("p99"), "{:.3f}"), str(r["deadline_misses"]),
                         _f(r["peak_rss_mb"], "{:.0f}"), _f(r["peak_pss_mb"], "{:.0f}")))
        ph = block.get("physics")
        if ph:
            a, b = ph["physics"], ph["physics_and_states"]
            rows.append((str(n), "physics only", _f(a["rtf"], "{:.3f}"), "", _f(a["wall_s"]), _f(a["cpu_s"], "{:.1f}"),
                         _f(a["cpu_ms_per_tick"]), "", "", "", "", ""))
            rows.append((str(n), "physics+states", _f(b["rtf"], "{:.3f}"), "", _f(b["wall_s"]),
                         _f(b["cpu_s"], "{:.1f}"), _f(b["cpu_ms_per_tick"]), "", "", "", "", ""))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = []
    for k, r in enumerate(rows):
        lines.append("| " + " | ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
                     + " |")
        if k == 0:
            lines.append("| " + " | ".join("-" * w if i < 2 else "-" * (w - 1) + ":" for i, w in enumerate(widths))
                         + " |")
    return "\n".join(lines)


def _derive(block: dict) -> None:
    runs = {r["layout"]: r for r in block["runs"]}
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


def targets(results: dict) -> list[dict]:
    block = results["segments"].get("10") or results["segments"].get(10)
    if not block:
        return []
    runs = {r["layout"]: r for r in block["runs"]}
    out = []

    def add(what, value, goal, ok):
        out.append({"target": what, "value": value, "goal": goal, "met": bool(ok) if value is not None else None})
    if "processes" in runs:
        r = runs["processes"]
        add("processes RTF >= 1.0", r["rtf"], TARGETS["processes_rtf"], r["rtf"] >= TARGETS["processes_rtf"])
        add("processes peak RSS <= 1.5 GB", r["peak_rss_mb"], TARGETS["processes_peak_rss_mb"],
            r["peak_rss_mb"] <= TARGETS["processes_peak_rss_mb"])
    if "single-process" in runs:
        r = runs["single-process"]
        add("single-process RTF >= 2.0", r["rtf"], TARGETS["single_process_rtf"],
            r["rtf"] >= TARGETS["single_process_rtf"])
        add("single-process peak RSS <= 400 MB", r["peak_rss_mb"], TARGETS["single_process_peak_rss_mb"],
            r["peak_rss_mb"] <= TARGETS["single_process_peak_rss_mb"])
    for name in ("single-process", "processes"):
        r = runs.get(name)
        if r is not None and r.get("rtf_vs_direct") is not None:
            add(f"{name} RTF >= 0.5 x direct", r["rtf_vs_direct"], TARGETS["ros_vs_direct"],
                r["rtf_vs_direct"] >= TARGETS["ros_vs_direct"])
    for r in block["runs"]:
        if r.get("record_overhead") is not None:
            add(f"{r['layout']} recording overhead < 15 %", r["record_overhead"], TARGETS["record_overhead"],
                r["record_overhead"] < TARGETS["record_overhead"])
    for r in block["runs"]:
        add(f"{r['layout']} deadline misses == 0", r["deadline_misses"], 0, r["deadline_misses"] == 0)
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    err = sys.stderr
    try:
        segments = [int(x) for x in args.segments.split(",") if x.strip()]
        layouts = [x.strip() for x in args.layouts.split(",") if x.strip()]
    except ValueError:
        print(f"{PROG}: error: --segments takes comma-separated integers", file=err)
        return 2
    bad = [x for x in layouts if x not in LAYOUTS]
    if bad or not layouts:
        print(f"{PROG}: error: unknown layout {bad[0] if bad else '(none)'}; choose from {', '.join(LAYOUTS)}",
              file=err)
        return 2
    if not segments or min(segments) < 2:
        print(f"{PROG}: error: --segments must be integers >= 2", file=err)
        return 2
    if max(segments) > MAX_SEGMENTS:
        print(f"{PROG}: error: --segments {max(segments)}: at most {MAX_SEGMENTS} (the robot is one PyBullet "
              f"body with 10N - 2 links; PyBullet's state queries fail at 128 links per body)", file=err)
        return 2
    if not args.seconds > 0:
        print(f"{PROG}: error: --seconds must be > 0", file=err)
        return 2
    results = {"command": " ".join([PROG] + list(sys.argv[1:] if argv is None else argv)),
               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "machine": machine_info(),
               "scenario": args.scenario, "seconds": args.seconds, "layouts": layouts, "segments": {}}
    tmp = None
    root = args.keep
    if root is None:
        tmp = tempfile.TemporaryDirectory(prefix="fcp-bench-")
        root = Path(tmp.name)
    try:
        for n in segments:
            block = {"runs": []}
            results["segments"][str(n)] = block
            if not args.no_physics:
                if not args.quiet:
                    print(f"{PROG}: N={n}: physics only ...", file=err, flush=True)
                block["physics"] = run_physics(n, args.seconds, args.scenario)
            plan = [(layout, False) for layout in layouts]
            if args.record:
                plan = [x for layout in layouts
                        for x in ([(layout, False)] + ([(layout, True)] if layout != "direct" else []))]
            for layout, record in plan:
                label = layout + ("+record" if record else "")
                if not args.quiet:
                    print(f"{PROG}: N={n}: {label} (load {' '.join(map(str, _load()))}) ...", file=err, flush=True)
                run_dir = root / f"N{n}-{label}"
                r = run_layout(layout, n, args.seconds, args.scenario, run_dir,
                               domain_id=args.domain_id, sample_period_s=args.sample_period,
                               startup_timeout_s=args.startup_timeout,
                               record=run_dir / "bench.mcap" if record else None)
                block["runs"].append(r)
                if not args.quiet:
                    lat = r["latency_ms"] or {}
                    print(f"{PROG}:   RTF {r['rtf']}, CPU {r['cpu_s']} s ({r['cpu_ms_per_tick']} ms/tick in the "
                          f"loop), latency p50 {lat.get('p50')} ms, peak RSS {r['peak_rss_mb']} MB, "
                          f"trajectory {r['trajectory_sha256'][:16]}"
                          + (f", bag {r['bag_mb']} MB" if record else ""), file=err, flush=True)
            _derive(block)
    except RuntimeError as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return 1
    finally:
        if tmp is not None:
            tmp.cleanup()
    results["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    results["load_end"] = _load()
    results["targets"] = targets(results)
    print(table(results))
    loads = [tuple(r["load_before"]) for b in results["segments"].values() for r in b["runs"]]
    print(f"load average (1, 5, 15 min) before the runs: {', '.join('/'.join(map(str, l)) for l in loads)}; "
          f"at the end {'/'.join(map(str, results['load_end']))}; {results['machine']['cores']} cores, "
          f"{results['machine']['cpu_model']}")
    for n, block in results["segments"].items():
        runs = {r["layout"]: r for r in block["runs"]}
        parts = [f"{k} RTF / direct RTF = {r['rtf_vs_direct']:.2f}" for k, r in runs.items()
                 if k != "direct" and r.get("rtf_vs_direct") is not None]
        parts += [f"{k}: recording overhead {r['record_overhead']:+.1%}, bag {r['bag_mb']:.1f} MB "
                  f"({r['bag_mb_per_min']:.1f} MB per sim minute)"
                  for k, r in runs.items() if r.get("record_overhead") is not None]
        ph = block.get("physics")
        if ph:
            parts += [f"physics share of {k}'s wall time {r['physics_share']:.0%}" for k, r in runs.items()]
            parts.append(f"physics-only RTF {ph['physics']['rtf']:.2f}")
        parts.append("trajectories identical" if block["trajectories_identical"] else "TRAJECTORIES DIFFER")
        print(f"N={n}: " + "; ".join(parts))
    for t in results["targets"]:
        print(f"target {t['target']}: {t['value']} -> {'met' if t['met'] else 'NOT met'}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"{PROG}: results in {args.json}", file=err)
    return 0 if all(b["trajectories_identical"] for b in results["segments"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
