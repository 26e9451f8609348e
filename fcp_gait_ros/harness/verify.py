"""Kinematic verification of the FCP automata (docs/verification.md).

    python -m fcp_gait_ros.harness.verify --ticks 20000 --segments 10 --commands forward,left,right --json

runs all 2N automata as independent controllers exchanging only message objects with
one tick of delay (fcp_gait_ros.core.lockstep) on the idealised body of
fcp_gait_ros.harness.kinematic_plant, splits the ticks evenly between the commands, and prints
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

import numpy as np
import yaml

from fcp_gait_ros.core.allocation import parse_command
from fcp_gait_ros.core.config import ConfigError, load_config, replace_flat
from fcp_gait_ros.core.control_area import control_area
from fcp_gait_ros.core.lockstep import DirectLoop
from fcp_gait_ros.core.metrics import RunMetrics, percentiles
from fcp_gait_ros.core.pose import quat_to_matrix
from fcp_gait_ros.harness.kinematic_plant import DEFAULT_SWING_SPEED, DEFAULT_TRACKING, KinematicPlant, friction_force_cap

__all__ = ["run_verification", "main"]

#: A leg that stays this long in one mode counts as a deadlock [s].  The longest normal
#: stay is a stance that waits for the relay wave to come back to the leg: ~8 s at N = 3,
#: ~17 s at N = 20 on this harness (docs/verification.md).
DEADLOCK_S = 20.0
#: A relayed point farther than this outside A_i was clamped into it by the automaton [m].
CLAMP_TOLERANCE_M = 1e-3


class RelayAudit:
    """Splits the relay errors of RunMetrics by whether the relayed point was allowed.

    At every landing of a leg i > 1 (mode 3 -> 4) it takes, like RunMetrics, the fore leg's
    contact point moved 2R backward along the fore trunk's x axis, and expresses it in the
    landing leg's frame C_i^s.  If that point lies outside A_i, the automaton clamped
    P_new_i into A_i ("the area in which the leg tip is permitted to contact a terrain",
    automaton._update), and the landing is off the relayed point *by design*; those
    landings are counted in ``relay_clamped_landings`` with their clamp distance, and
    ``relay_error_unclamped_m`` holds the errors of all the others.
    """

    def __init__(self, cfg, plant: KinematicPlant):
        self.plant, self.radius = plant, cfg.gait.relay_offset_radius_m
        self.area = control_area(cfg)
        self.prev_modes = None
        self.unclamped: list[float] = []
        self.clamp_m: list[float] = []

    def on_tick(self, k, states, commands) -> None:
        modes = [c.mode for c in commands]
        if self.prev_modes is not None:
            tips = self.plant.tip_world_positions()
            poses = self.plant.trunk_poses()
            for j, (was, now) in enumerate(zip(self.prev_modes, modes)):
                if j < 2 or not (was == 3 and now == 4):
                    continue
                backward = -quat_to_matrix(poses[j // 2 - 1, 3:7])[:, 0]
                relayed = tips[j - 2] + 2.0 * self.radius * backward
                error = float(np.linalg.norm(tips[j] - relayed))
                in_leg = self.plant._one_world_to_leg(j, relayed)
                clamp = float(np.linalg.norm(in_leg - np.clip(in_leg, self.area.lower, self.area.upper)))
                if clamp > CLAMP_TOLERANCE_M:
                    self.clamp_m.append(clamp)
                else:
                    self.unclamped.append(error)
        self.prev_modes = modes

    def summary(self) -> dict:
        return {"relay_error_unclamped_m": percentiles(self.unclamped),
                "relay_clamped_landings": len(self.clamp_m),
                "relay_clamp_m": percentiles(self.clamp_m)}


def run_verification(cfg, ticks: int, commands: list[str], tracking: float = DEFAULT_TRACKING,
                     swing_speed: float = DEFAULT_SWING_SPEED, yaw_spring: float | None = None,
                     deadlock_s: float = DEADLOCK_S, friction: bool = True) -> dict:
    """Run the harness and return its summary dict (the ticks split evenly between the
    commands, in order)."""
    # The harness models no contact forces (LegState.normal_force is 0): load sharing,
    # which follows the tip's normal force, would read every stance leg as unloaded.
    cfg = replace_flat(cfg, {"gait.stance.load_gain_m": 0.0})
    dt = cfg.sim.control_dt_s
    phase_ticks = max(1, ticks // max(1, len(commands)))
    schedule = [(k * phase_ticks, parse_command(c)) for k, c in enumerate(commands)]
    plant = KinematicPlant(cfg, tracking=tracking, swing_speed=swing_speed, yaw_spring=yaw_spring,
                           friction=friction)
    metrics = RunMetrics(cfg.robot.segments, dt, cfg.gait.relay_offset_radius_m,
                         deadlock_ticks=int(round(deadlock_s / dt)),
                         phases=[(k * dt, c.name.lower()) for k, c in schedule])
    relay = RelayAudit(cfg, plant)
    loop = DirectLoop(cfg, plant, schedule, observers=[
        lambda k, states, cmds: metrics.on_tick(k, [c.mode for c in cmds], plant.trunk_poses(),
                                                plant.tip_world_positions()),
        relay.on_tick])
    start = time.perf_counter()
    loop.run(ticks)
    summary = metrics.summary()
    summary.update(relay.summary())
    summary.update({"segments": cfg.robot.segments, "commands": commands,
                    "tracking": tracking, "swing_speed_mps": swing_speed,
                    "yaw_spring_m2": round(plant.yaw_spring, 6), "deadlock_s": deadlock_s,
                    "in_mode_4_guard": cfg.gait.in_mode_4_guard,
                    "lift_when_fore_ready": cfg.gait.lift_when_fore_ready,
                    "slip_events": plant.slips, "slip_m": round(plant.slip_m, 4),
                    "friction": friction, "leg_stiffness_n_per_m": round(plant.stiffness, 1),
                    "friction_cap_all_stance_n": round(friction_force_cap(cfg, 2 * cfg.robot.segments), 2),
                    "friction_slip_events": plant.friction_slips,
                    "friction_slip_m": round(plant.friction_slip_m, 4),
                    "wall_time_s": round(time.perf_counter() - start, 3)})
    return summary


def is_clean(summary: dict) -> bool:
    return (summary["coupled_swing_violations"] == 0 and not summary["deadlock"]
            and summary["steps_per_leg"]["min"] > 0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fcp_gait_ros.harness.verify", description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=20000, help="control ticks to run (10 ms each)")
    parser.add_argument("--segments", type=int, default=None, help="N (default: the config's)")
    parser.add_argument("--commands", default="forward", help="comma-separated: forward,left,right,stop")
    parser.add_argument("--config", default=None, help="parameter file (default: config/fcp_gait.yaml)")
    parser.add_argument("--guard", choices=("partner_in_stance", "literal"), default=None,
                        help="reading of the In-Mode-4 guard (default: the config's)")
    parser.add_argument("--tracking", type=float, default=DEFAULT_TRACKING,
                        help="fraction of the step to the stance legs' equilibrium the body makes per tick")
    parser.add_argument("--swing-speed", type=float, default=DEFAULT_SWING_SPEED,
                        help="speed of a swing tip relative to its trunk [m/s]")
    parser.add_argument("--yaw-spring", type=float, default=None,
                        help="intersegment yaw springs over leg stiffness [m^2/rad^2] (default: k_y l^2 / K_p)")
    parser.add_argument("--deadlock-s", type=float, default=DEADLOCK_S,
                        help="a leg this long in one mode is a deadlock [s]")
    parser.add_argument("--no-friction", action="store_true",
                        help="stance tips hold any force (the body model before the friction cap)")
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
        if not 0.0 < args.tracking <= 1.0 or args.swing_speed <= 0.0 or args.deadlock_s <= 0.0 \
                or (args.yaw_spring is not None and args.yaw_spring < 0.0):
            raise ValueError("--tracking must lie in (0, 1], --swing-speed and --deadlock-s be "
                             "positive, --yaw-spring not negative")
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
    summary = run_verification(cfg, args.ticks, commands, args.tracking, args.swing_speed,
                               args.yaw_spring, args.deadlock_s, friction=not args.no_friction)
    if args.json:
        print(json.dumps(summary))
    else:
        print(json.dumps(summary, indent=2))
        print("clean" if is_clean(summary) else "NOT clean", file=sys.stderr)
    return 0 if is_clean(summary) else 1


if __name__ == "__main__":
    sys.exit(main())
