"""Short versions of the shipped scenarios, run in the direct layout (no ROS), for the gait
regression tests (test_gait_regression.py).  ``python test/gait_short_runs.py NAME`` prints
the measured figures of one run as JSON -- the numbers the thresholds were derived from.
"""
from __future__ import annotations

import functools
import json
import sys

import numpy as np

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.scenario import load_scenario, parse_scenario
from fcp_gait_ros.sim.run import run_scenario

#: name -> (scenario dict overrides or shipped name, sim seconds)
SHORT_RUNS = {
    "flat": ("flat", 12.0),
    # forward 2 s, left 10 s, forward 5 s, right 10 s: both turns on a body already walking,
    # with a forward phase between them as in turn.yaml (straight from left into right, the
    # right phase still turned left: +23 deg, the rear legs carry the left turn's Delta)
    "turn": ({"name": "turn_short", "duration_s": 27.0, "terrain": {"type": "flat"},
              "commands": [{"t": 0.0, "command": "forward"}, {"t": 2.0, "command": "left"},
                           {"t": 12.0, "command": "forward"}, {"t": 17.0, "command": "right"}]}, 27.0),
    # the climb: all trunks on the top tread by 32.3 s in the 120 s run
    "stairs": ("stairs", 40.0),
    "box": ("box", 12.0),
    "rough": ("rough", 12.0),
}


@functools.lru_cache(maxsize=None)
def run_short(name: str) -> dict:
    """The run summary of the short run ``name`` plus the head trunk's path (x, y, z per
    tick, world frame [m]) and its highest z (computed once per test session; callers
    only read it)."""
    spec, duration = SHORT_RUNS[name]
    scenario = load_scenario(spec) if isinstance(spec, str) else parse_scenario(spec)
    cfg = load_config()
    head = []

    def record_head(run, loop):
        loop.observers.append(lambda k, s, c: head.append(run.sim.trunk_poses()[0, :3].copy()))
    summary = run_scenario(cfg, scenario, ticks=int(round(duration / cfg.sim.control_dt_s)),
                           keep_history=False, hooks=[record_head]).summary
    path = np.array(head)
    summary["head_max_z_m"] = float(path[:, 2].max())
    summary["head_z0_m"] = float(path[0, 2])
    summary["head_path_m"] = path
    return summary


def head_where_x_reaches(summary: dict, x: float) -> np.ndarray:
    """The head trunk's (x, y, z) [m] at the first tick its x reached ``x`` (the last tick's
    if it never did)."""
    path = summary["head_path_m"]
    reached = path[:, 0] >= x
    return path[int(np.argmax(reached)) if reached.any() else -1]


def box_centre_x(name: str = "box") -> float:
    """x [m] of the box's centre line in the shipped scenario ``name``."""
    return float(load_scenario(name).terrain.position_m[0])


if __name__ == "__main__":
    out = run_short(sys.argv[1])
    print(json.dumps({k: out[k] for k in ("forward_m", "lateral_m", "heading_change_deg", "fallen",
                                          "fallen_reason", "relay_error_m", "steps_per_leg",
                                          "coupled_swing_violations", "phases", "head_max_z_m",
                                          "head_z0_m", "segments_on_top", "all_on_top_at_s", "rtf")}, default=float))
    if sys.argv[1] == "box":
        print(json.dumps({"head_over_box_centre_m": [float(v) for v in head_where_x_reaches(out, box_centre_x())]}))
