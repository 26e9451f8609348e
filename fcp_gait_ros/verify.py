"""Kinematic verification of the FCP automata (issue 3, item 7).

    python -m fcp_gait_ros.verify --ticks 20000 --segments 10 --commands forward,left,right --json

runs all 2N automata as independent controllers exchanging only message objects with
one tick of delay (fcp_gait_ros.lockstep) on the idealised body of
fcp_gait_ros.kinematic_plant, splits the ticks evenly between the commands, and prints
one JSON object: ticks, steps_per_leg, relay_error_m, coupled_swing_violations,
pair_swing_ticks, adjacent_swing_ticks, deadlock, heading_change_deg per phase, ...
Exit code 0 when the run is clean (no violation, no deadlock, every leg stepping),
1 otherwise, 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import yaml

from fcp_gait_ros.allocation import parse_command
from fcp_gait_ros.config import ConfigError, load_config, replace_flat
from fcp_gait_ros.kinematic_plant import DEFAULT_SWING_SPEED, DEFAULT_TRACKING, KinematicPlant
from fcp_gait_ros.lockstep import DirectLoop
from fcp_gait_ros.metrics import RunMetrics

__all__ = ["run_verification", "main"]

#: A leg that stays this long in one mode counts as a deadlock [s].
DEADLOCK_S = 20.0


def run_verification(cfg, ticks: int, commands: list[str], tracking: float = DEFAULT_TRACKING,
                     swing_speed: float = DEFAULT_SWING_SPEED) -> dict:
    """Run the harness and return its summary dict."""
    dt = cfg.sim.control_dt_s
    phase_ticks = max(1, ticks // max(1, len(commands)))
    schedule = [(k * phase_ticks, parse_command(c)) for k, c in enumerate(commands)]
    plant = KinematicPlant(cfg, tracking=tracking, swing_speed=swing_speed)
    metrics = RunMetrics(cfg.robot.segments, dt, cfg.gait.relay_offset_radius_m,
                         deadlock_ticks=int(DEADLOCK_S / dt),
                         phases=[(k * dt, c.name.lower()) for k, c in schedule])
    loop = DirectLoop(cfg, plant, schedule, observers=[
        lambda k, states, cmds: metrics.on_tick(k, [c.mode for c in cmds], plant.trunk_poses(),
                                                plant.tip_world_positions())])
    start = time.perf_counter()
    loop.run(ticks)
    summary = metrics.summary()
    summary.update({"segments": cfg.robot.segments, "commands": commands,
                    "tracking": tracking, "swing_speed_mps": swing_speed,
                    "in_mode_4_guard": cfg.gait.in_mode_4_guard,
                    "slip_events": plant.slips, "slip_m": round(plant.slip_m, 4),
                    "wall_time_s": round(time.perf_counter() - start, 3)})
    return summary


def is_clean(summary: dict) -> bool:
    return (summary["coupled_swing_violations"] == 0 and not summary["deadlock"]
            and summary["steps_per_leg"]["min"] > 0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fcp_gait_ros.verify", description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=20000, help="control ticks to run (10 ms each)")
    parser.add_argument("--segments", type=int, default=None, help="N (default: the config's)")
    parser.add_argument("--commands", default="forward", help="comma-separated: forward,left,right,stop")
    parser.add_argument("--config", default=None, help="parameter file (default: config/fcp_gait.yaml)")
    parser.add_argument("--guard", choices=("partner_in_stance", "literal"), default=None,
                        help="reading of the In-Mode-4 guard (default: the config's)")
    parser.add_argument("--tracking", type=float, default=DEFAULT_TRACKING)
    parser.add_argument("--swing-speed", type=float, default=DEFAULT_SWING_SPEED)
    parser.add_argument("--param", action="append", default=[], metavar="KEY:=VALUE",
                        help="override one parameter of the config (repeatable), e.g. gait.allocation.front_x_m:=0.5")
    parser.add_argument("--json", action="store_true", help="print the JSON object only")
    args = parser.parse_args(argv)
    try:
        commands = [c.strip() for c in args.commands.split(",") if c.strip()]
        for c in commands:
            parse_command(c)
        if args.ticks <= 0:
            raise ValueError("--ticks must be positive")
        cfg = load_config(args.config)
        overrides = {}
        if args.segments is not None:
            overrides["robot.segments"] = args.segments
        if args.guard is not None:
            overrides["gait.in_mode_4_guard"] = args.guard
        for item in args.param:
            key, sep, value = item.partition(":=")
            if not sep or not key:
                raise ValueError(f"--param expects KEY:=VALUE, got {item!r}")
            overrides[key.strip()] = yaml.safe_load(value)
        if overrides:
            cfg = replace_flat(cfg, overrides, source="command line")
    except (ValueError, ConfigError) as exc:
        print(f"verify: error: {exc}", file=sys.stderr)
        return 2
    summary = run_verification(cfg, args.ticks, commands, args.tracking, args.swing_speed)
    if args.json:
        print(json.dumps(summary))
    else:
        print(json.dumps(summary, indent=2))
        print("clean" if is_clean(summary) else "NOT clean", file=sys.stderr)
    return 0 if is_clean(summary) else 1


if __name__ == "__main__":
    sys.exit(main())
