"""Physics-only real-time factor of the Simulation (no controller, no ROS).

    python -m fcp_gait_ros.sim.bench --segments 10 --seconds 10 [--pattern stand|wiggle]

``stand``: commands = IK of the initial tip (all tips in contact).  ``wiggle``: every
other leg lifted to P_up and put back every 0.2 s (about half the tips in contact, and
landings, as in walking).  Reports sim time / wall time of ``step_tick`` alone and with
``leg_states`` read every tick (what the simulator node does).
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.scenario import load_scenario
from fcp_gait_ros.sim.physics import Simulation


def _commands(sim: Simulation, pattern: str, k: int):
    cmds = sim.standing_commands()
    if pattern == "wiggle":
        geom = kinematics.LegGeometry.from_robot(sim.cfg.robot)
        for c in cmds:
            if (c.segment + (c.side is Side.RIGHT)) % 2 == (k // 20) % 2:
                c.desired_joint_angles = np.array(
                    kinematics.inverse(geom, modes.midair_point(sim.cfg.gait, c.side), c.side).angles)
    return cmds


def run(segments: int, seconds: float, pattern: str, scenario: str, with_states: bool) -> dict:
    cfg = load_config(overrides={"robot.segments": segments})
    sim = Simulation(cfg, load_scenario(scenario))
    ticks = int(round(seconds / cfg.sim.control_dt_s))
    all_cmds = [_commands(sim, pattern, k) for k in range(ticks)]
    contacts = 0
    t0 = time.perf_counter()
    for k in range(ticks):
        sim.apply_commands(all_cmds[k])
        sim.step_tick()
        if with_states:
            contacts += sum(s.contact for s in sim.leg_states())
    wall = time.perf_counter() - t0
    out = {"segments": segments, "pattern": pattern, "scenario": scenario, "leg_states": with_states,
           "sim_s": ticks * cfg.sim.control_dt_s, "wall_s": round(wall, 3),
           "rtf": round(ticks * cfg.sim.control_dt_s / wall, 2),
           "us_per_physics_step": round(wall / sim.physics_steps * 1e6, 1),
           "finite": sim.is_finite(), "max_joint_speed": round(sim.max_joint_speed(), 3)}
    if with_states:
        out["mean_tips_in_contact"] = round(contacts / ticks, 2)
    sim.close()
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pattern", choices=("stand", "wiggle"), default="stand")
    ap.add_argument("--scenario", default="flat")
    args = ap.parse_args(argv)
    for with_states in (False, True):
        print(json.dumps(run(args.segments, args.seconds, args.pattern, args.scenario, with_states)))


if __name__ == "__main__":
    main()
