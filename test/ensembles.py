"""Small perturbed ensembles of short runs, for the gait regression tests.

A walking body is chaotic: one trajectory says little about the gait, and a threshold on
one trajectory fails on the next seed or commit.  So each regression test runs a scenario
from a few perturbed starts (``sim.perturbation.seed``) in the direct layout, in parallel
(``fcp_gait_ros.sim.run.run_scenario`` in a process pool, one worker per core, at most
2), and asserts a success count with a margin (test_gait_regression.py says how each
margin was chosen).  ``FCP_TEST_SEED_OFFSET=K`` shifts every seed by K, so the suite can
be run with other perturbations: the margins must hold for them too.

    python test/ensembles.py flat 1 11       # print the per-seed figures a threshold rests on
"""
from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import os
import sys

import numpy as np

#: name -> (scenario name or inline scenario, sim seconds)
SHORT_RUNS = {
    "flat": ("flat", 12.0),
    # forward 2 s, left 10 s, forward 5 s, right 10 s: both turns on a body already walking,
    # with a forward phase between them as in turn.yaml
    "turn": ({"name": "turn_short", "duration_s": 27.0, "terrain": {"type": "flat"},
              "commands": [{"t": 0.0, "command": "forward"}, {"t": 2.0, "command": "left"},
                           {"t": 12.0, "command": "forward"}, {"t": 17.0, "command": "right"}]}, 27.0),
    # forward 2 s, left 8 s, forward 8 s: does forward hold the heading after a turn
    "forward_after_turn": ({"name": "forward_after_turn", "duration_s": 18.0, "terrain": {"type": "flat"},
                            "commands": [{"t": 0.0, "command": "forward"}, {"t": 2.0, "command": "left"},
                                         {"t": 10.0, "command": "forward"}]}, 18.0),
    # forward 6 s, stop 4 s, forward 3 s: does stop stop, and forward walk again
    "stop": ({"name": "stop_short", "duration_s": 13.0, "terrain": {"type": "flat"},
              "commands": [{"t": 0.0, "command": "forward"}, {"t": 6.0, "command": "stop"},
                           {"t": 10.0, "command": "forward"}]}, 13.0),
    # forward 2 s, right 10 s, stop 4 s, forward 3 s: does a stop in a turn stop (the body
    # walks rolled onto the inner side, on its inner tips)
    "stop_in_turn": ({"name": "stop_in_turn", "duration_s": 19.0, "terrain": {"type": "flat"},
                      "commands": [{"t": 0.0, "command": "forward"}, {"t": 2.0, "command": "right"},
                                   {"t": 12.0, "command": "stop"}, {"t": 16.0, "command": "forward"}]}, 19.0),
    # forward 3 s, then Twists of linear.x 0.1 m/s for 11 s and 0.346 m/s (the speed table's
    # range) for 8 s: does linear.x set the body's speed
    "twist_speeds": ({"name": "twist_speeds", "duration_s": 22.0, "terrain": {"type": "flat"},
                      "commands": [{"t": 0.0, "command": "forward"},
                                   {"t": 3.0, "twist": {"linear_x": 0.1, "angular_z": 0.0}},
                                   {"t": 14.0, "twist": {"linear_x": 0.346, "angular_z": 0.0}}]}, 22.0),
    # forward 2 s, then Twists of linear.x 0.3 m/s with angular.z 0.05, 0.1 and -0.1 rad/s
    # for 7 s each: does angular.z set the turn rate (within what the body turns at)
    "twist_turns": ({"name": "twist_turns", "duration_s": 23.0, "terrain": {"type": "flat"},
                     "commands": [{"t": 0.0, "command": "forward"},
                                  {"t": 2.0, "twist": {"linear_x": 0.3, "angular_z": 0.05}},
                                  {"t": 9.0, "twist": {"linear_x": 0.3, "angular_z": 0.1}},
                                  {"t": 16.0, "twist": {"linear_x": 0.3, "angular_z": -0.1}}]}, 23.0),
    "stairs": ("stairs", 20.0),
    # the stairs family's cell rise 0.15 m, run 0.8 m, 3 steps: shorter treads than the
    # shipped 1.0 m, where the family's stalls are (legs hanging at P_up)
    "stairs_short_treads": ({"name": "stairs_short_treads", "duration_s": 15.0,
                             "terrain": {"type": "stairs", "start_x_m": 1.5, "steps": 3, "rise_m": 0.15,
                                         "run_m": 0.8, "width_m": 20.0, "top_run_m": 60.0},
                             "commands": [{"t": 0.0, "command": "forward"}]}, 15.0),
    "box": ("box", 12.0),
    "rough": ("rough", 12.0),
}


def seed_offset() -> int:
    return int(os.environ.get("FCP_TEST_SEED_OFFSET", "0"))


def run_one(name: str, seed: int) -> dict:
    """The summary of short run ``name`` from perturbation ``seed``, plus the head trunk's
    path (``head_path_m``: x, y, z per tick, world frame [m])."""
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.core.scenario import load_scenario, parse_scenario
    from fcp_gait_ros.sim.run import run_scenario
    spec, duration = SHORT_RUNS[name]
    scenario = load_scenario(spec) if isinstance(spec, str) else parse_scenario(spec, f"<{name}>")
    cfg = load_config(overrides={"sim.perturbation.seed": seed})
    head = []

    def record_head(run, loop):
        loop.observers.append(lambda k, s, c: head.append(run.sim.trunk_poses()[0, :3].copy()))
    summary = run_scenario(cfg, scenario, ticks=int(round(duration / cfg.sim.control_dt_s)),
                           keep_history=False, hooks=[record_head]).summary
    summary["head_path_m"] = np.array(head)
    return summary


@functools.cache
def ensemble(name: str, count: int) -> tuple[dict, ...]:
    """Runs of ``name`` from seeds 1..count (+ FCP_TEST_SEED_OFFSET), in parallel; computed
    once per test session."""
    seeds = [seed_offset() + k for k in range(1, count + 1)]
    workers = max(1, min(2, os.cpu_count() or 1))
    with cf.ProcessPoolExecutor(workers) as pool:
        return tuple(pool.map(run_one, [name] * count, seeds))


def phase(summary: dict, command: str) -> dict:
    """The first phase of ``command`` in a run summary."""
    return next(p for p in summary["phases"] if p["command"] == command)


def head_where_x_reaches(summary: dict, x: float) -> np.ndarray:
    """The head trunk's (x, y, z) [m] at the first tick its x reached ``x`` (the last tick's
    if it never did)."""
    path = summary["head_path_m"]
    reached = path[:, 0] >= x
    return path[int(np.argmax(reached)) if reached.any() else -1]


def time_head_rises(summary: dict, height_m: float, control_dt_s: float = 0.01):
    """Sim time [s] at which the head trunk is first ``height_m`` above its start, or None."""
    path = summary["head_path_m"]
    hit = np.nonzero(path[:, 2] - path[0, 2] >= height_m)[0]
    return float(hit[0] * control_dt_s) if hit.size else None


if __name__ == "__main__":
    name, first, stop = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    seeds = list(range(first, stop))
    with cf.ProcessPoolExecutor(max(1, min(2, os.cpu_count() or 1))) as pool:
        summaries = list(pool.map(run_one, [name] * len(seeds), seeds))
    for seed, s in zip(seeds, summaries):
        path = s.pop("head_path_m")
        keep = ("forward_m", "lateral_m", "heading_change_deg", "fallen", "fallen_reason", "trunk_leaning_s",
                "coupled_swing_violations", "segments_on_top")
        print(json.dumps({"seed": seed, **{k: s[k] for k in keep},
                          "phases": [(p["command"], p["heading_change_deg"]) for p in s["phases"]],
                          "steering": [{k: p.get(k) for k in ("heading_ref_change_deg", "heading_error_late_max_deg",
                                                              "turn_ratio", "turn_rate_deg_s", "speed_ratio",
                                                              "stop_travel_m", "stop_turn_deg", "stop_rest_after_s",
                                                              "forward_m")} for p in s["phases"]],
                          "relay_p95": s["relay_error_m"]["p95"], "steps_min": s["steps_per_leg"]["min"],
                          "head_rise_m": float(path[:, 2].max() - path[0, 2]),
                          "head_rise_t": {h: time_head_rises({"head_path_m": path}, h)
                                          for h in (0.1, 0.25, 0.35, 0.4, 0.55)},
                          "head_end_xy": path[-1, :2].tolist()}))
