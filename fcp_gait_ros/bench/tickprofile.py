"""Where a tick's time goes in the direct layout: cProfile over DirectLoop + SimulationRun.

    python -m fcp_gait_ros.bench.tickprofile [--ticks 500] [--segments 10] [--scenario flat]
                                         [--warmup 100] [--top 25] [--pstats FILE]

Runs ``--warmup`` ticks unprofiled (the gait starts), then ``--ticks`` ticks under
cProfile, and prints ms per tick of the parts of a tick (physics stepping, the 2N
controller steps, the states, the run metrics, ...), then the top functions by own
time.  cProfile adds its own overhead to every Python call (about +20 % here), so the
shares are what counts; the wall time without the profiler is printed first.
docs/speed.md quotes its output.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.scenario import load_scenario
from fcp_gait_ros.sim.run import scenario_loop

__all__ = ["profile_direct", "main"]

#: (label, module suffix or None, function name) -> cumulative time of that function per tick
PARTS = [
    ("tick (DirectLoop.step)", "lockstep.py", "step"),
    ("  PyBullet stepSimulation", None, "<built-in method pybullet.stepSimulation>"),
    ("  Simulation.step_tick (physics + PD torques)", "physics.py", "step_tick"),
    ("  2N LegController.step", "controller.py", "step"),
    ("  neighbour_inputs", "lockstep.py", "neighbour_inputs"),
    ("  Simulation.leg_states", "physics.py", "leg_states"),
    ("  SimulationRun.advance (metrics + physics)", "run.py", "advance"),
    ("  RunMetrics.on_tick", "metrics.py", "on_tick"),
    ("  Operator.steering", "operator_logic.py", "steering"),
]


def _cum(stats: pstats.Stats, suffix, name) -> tuple[float, int]:
    total, calls = 0.0, 0
    for (filename, _line, func), (_cc, nc, _tt, ct, _callers) in stats.stats.items():
        if func == name and (suffix is None or filename.endswith(suffix)):
            total += ct
            calls += nc
    return total, calls


def profile_direct(ticks: int = 500, segments: int = 10, scenario: str = "flat", warmup: int = 100,
                   pstats_path=None) -> dict:
    """``warmup`` ticks, then ``ticks`` timed ticks, then ``ticks`` ticks under cProfile, on
    the loop of :func:`fcp_gait_ros.sim.run.scenario_loop`."""
    cfg = load_config(overrides={"robot.segments": segments})
    with scenario_loop(cfg, load_scenario(scenario), keep_history=False) as (_run, loop):
        for _ in range(warmup):
            loop.step()
        t0 = time.perf_counter()
        for _ in range(ticks):
            loop.step()
        plain_ms = 1e3 * (time.perf_counter() - t0) / ticks
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(ticks):
            loop.step()
        prof.disable()
    if pstats_path:
        prof.dump_stats(str(pstats_path))
    st = pstats.Stats(prof)
    parts = []
    for label, suffix, name in PARTS:
        ct, calls = _cum(st, suffix, name)
        parts.append({"part": label, "ms_per_tick": round(1e3 * ct / ticks, 3),
                      "calls_per_tick": round(calls / ticks, 2)})
    top = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)
    own = [{"function": f"{fn.rsplit('/', 1)[-1]}:{line}({func})", "own_ms_per_tick": round(1e3 * tt / ticks, 3),
            "calls_per_tick": round(nc / ticks, 2)} for (fn, line, func), (_cc, nc, tt, _ct, _c) in top]
    return {"segments": segments, "ticks": ticks, "warmup": warmup, "scenario": scenario,
            "wall_ms_per_tick_unprofiled": round(plain_ms, 3), "parts": parts, "own_time": own}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=500)
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--scenario", default="flat")
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--pstats", default=None, metavar="FILE", help="also dump the raw cProfile stats here")
    a = ap.parse_args(argv)
    r = profile_direct(a.ticks, a.segments, a.scenario, a.warmup, a.pstats)
    print(f"direct layout, N = {r['segments']}, scenario {r['scenario']}: {r['ticks']} ticks after "
          f"{r['warmup']} warm-up ticks; unprofiled {r['wall_ms_per_tick_unprofiled']:.3f} ms/tick")
    print(f"{'part':48s} {'ms/tick':>8s} {'calls/tick':>10s}")
    for p in r["parts"]:
        print(f"{p['part']:48s} {p['ms_per_tick']:8.3f} {p['calls_per_tick']:10.2f}")
    print(f"\ntop {a.top} by own time")
    for f in r["own_time"][:a.top]:
        print(f"{f['own_ms_per_tick']:8.3f} ms {f['calls_per_tick']:8.2f}/tick  {f['function']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
