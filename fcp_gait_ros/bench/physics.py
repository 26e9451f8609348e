"""Physics alone: PyBullet stepping of the robot with canned standing commands (every tip
held at its initial point, all 2N in contact), no controller, no ROS.

    python -m fcp_gait_ros.bench.physics --segments 10 --seconds 10 [--params FILE] [--param KEY:=VALUE]
                                         [--only physics|physics_and_states]

Prints one JSON object: wall and CPU time per tick of ``Simulation.step_tick`` alone
(``physics``) and of what the simulator does every tick whatever the layout
(``physics_and_states``: step_tick + leg_states + the run metrics' reads), and the
real-time factors (``--only``: one of the two).  fcp-bench runs it in a subprocess next to
the layouts.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.options import parse_param_overrides
from fcp_gait_ros.core.scenario import load_scenario
from fcp_gait_ros.sim.physics import Simulation

__all__ = ["measure", "main", "PARTS"]

#: the two timed parts: step_tick alone, and step_tick with the reads of every tick
PARTS = ("physics", "physics_and_states")


def measure(segments: int, seconds: float, scenario: str = "flat", overlays=(), overrides=None,
            parts=PARTS) -> dict:
    cfg = load_config(overlays=overlays, overrides={**(overrides or {}), "robot.segments": segments})
    dt = cfg.sim.control_dt_s
    ticks = max(1, int(round(seconds / dt)))
    out = {"segments": segments, "sim_s": round(ticks * dt, 6), "ticks": ticks,
           "commands": "standing (all tips in contact)", "structure": cfg.sim.structure}
    for name in parts:
        with_states = name == "physics_and_states"
        sim = Simulation(cfg, load_scenario(scenario))
        commands = sim.standing_commands()
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(ticks):
            sim.apply_commands(commands)
            sim.step_tick()
            if with_states:
                sim.leg_states()
                sim.trunk_poses()
                sim.tip_world_positions()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        out[name] = {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                     "rtf": round(ticks * dt / wall, 3), "rtf_cpu": round(ticks * dt / cpu, 3),
                     "wall_ms_per_tick": round(1e3 * wall / ticks, 3),
                     "cpu_ms_per_tick": round(1e3 * cpu / ticks, 3),
                     "us_per_physics_step": round(1e6 * wall / sim.physics_steps, 1)}
        sim.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="flat")
    ap.add_argument("--params", action="append", default=[], metavar="FILE", help="parameter file overlay")
    ap.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE", help="one override")
    ap.add_argument("--only", choices=PARTS, default=None, help="time this part only")
    args = ap.parse_args(argv)
    print(json.dumps(measure(args.segments, args.seconds, args.scenario, args.params,
                             parse_param_overrides(args.param), PARTS if args.only is None else (args.only,))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
