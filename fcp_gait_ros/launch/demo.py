"""The demo of the README: the robot turning (Fig. 11) and climbing stairs (Fig. 12).

    scripts/demo.sh [--layout processes|single-process|direct] [--gui] [--quick]

runs the ``turn`` and ``stairs`` scenarios with the whole node graph (default layout:
one process per node), records each run as an MCAP bag, writes the figures of each run
(first legs' contact points, gait diagram, trunk paths; snapshots of the stairs climb)
and a moving picture of each run (animation.gif, its frames rendered by the simulator
during the run), and prints one summary table.  Everything lands in runs/demo-<time>/.  ``--quick``
shortens both runs (for a first look, or a slow machine).  Both use the shipped
configuration, config/fcp_gait.yaml (measured: docs/results.md).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from fcp_gait_ros.report.snapshots import climb_times

__all__ = ["main"]

#: (scenario, sim seconds of the full demo, of --quick)
RUNS = (("turn", 60.0, 20.0), ("stairs", 120.0, 30.0))
#: frames per sim second of the runs' moving pictures, and how much faster they play
ANIMATION_FPS, ANIMATION_SPEED = 2.5, 4.0

#: Columns of the summary table: (header, summary key or phase extractor, format)
COLUMNS = (("scenario", "scenario", "{}"), ("layout", "layout", "{}"),
           ("sim s", "sim_time_s", "{:.0f}"), ("RTF", "rtf", "{:.2f}"),
           ("forward m", "forward_m", "{:+.2f}"), ("lateral m", "lateral_m", "{:+.2f}"),
           ("heading °", "heading_change_deg", "{:+.0f}"), ("fallen", "fallen", "{}"),
           ("on top", "segments_on_top", "{}"), ("relay p95 m", None, "{}"),
           ("violations", "coupled_swing_violations", "{}"))


def _python() -> str:
    return sys.executable


def _run(cmd: list[str]) -> int:
    print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
    return subprocess.call(cmd)


def _cell(summary: dict, key, fmt: str) -> str:
    if key is None:
        value = summary.get("relay_error_m", {}).get("p95")
        return "-" if value is None else f"{value:.3f}"
    value = summary.get(key)
    return "-" if value is None else fmt.format(value)


def summary_table(summaries: list[dict]) -> str:
    """A plain-text table of the runs' summaries, with each run's per-phase heading."""
    rows = [[h for h, _, _ in COLUMNS]]
    rows += [[_cell(s, key, fmt) for _, key, fmt in COLUMNS] for s in summaries]
    widths = [max(len(r[c]) for r in rows) for c in range(len(COLUMNS))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in rows]
    for s in summaries:
        for p in s.get("phases", []):
            lines.append(f"  {s['scenario']}: {p['command']:<8} {p['t0_s']:5.1f}-{(p['t1_s'] or 0):5.1f} s  "
                         f"forward {p['forward_m']:+.2f} m  heading {p['heading_change_deg']:+.0f}°")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/demo.sh", description=__doc__.split("\n\n")[0])
    parser.add_argument("--layout", default="processes", choices=("processes", "single-process", "direct"))
    parser.add_argument("--gui", action="store_true", help="open the PyBullet window (needs a display)")
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--out", default=None, help="folder for the runs (default runs/demo-<time>)")
    args = parser.parse_args(argv)
    out = Path(args.out or f"runs/demo-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    summaries, failed = [], []
    start = time.perf_counter()
    for scenario, full_s, quick_s in RUNS:
        run_dir = out / scenario
        duration = quick_s if args.quick else full_s
        cmd = [_python(), "-m", "fcp_gait_ros.launch.cli", "--layout", args.layout, "--scenario", scenario,
               "--duration", str(duration), "--run-dir", str(run_dir)]
        if args.layout != "direct":                     # the direct layout has no topics
            cmd += ["--record", str(run_dir / f"{scenario}.mcap")]
        if args.gui:
            cmd.append("--gui")
        if scenario == "stairs":                        # Fig. 12: rendered by the simulator itself
            cmd += ["--snapshot-times", ",".join(f"{t:g}" for t in climb_times(duration))]
        cmd += ["--animation", f"{ANIMATION_FPS:g}"]   # the frames of animation.gif, also by the simulator
        if _run(cmd) != 0:
            failed.append(scenario)
            continue
        summaries.append(json.loads((run_dir / "summary.json").read_text()))
        # snapshots.png from snapshots.npz, animation.gif from animation.npz
        _run([_python(), "-m", "fcp_gait_ros.report", str(run_dir), "--animation-speed", f"{ANIMATION_SPEED:g}"])
    print(f"\nFCP demo ({time.perf_counter() - start:.0f} s wall), runs and figures in {out}/\n")
    print(summary_table(summaries))
    if failed:
        print(f"\nfailed: {', '.join(failed)} (see the node logs in {out}/<scenario>/)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
