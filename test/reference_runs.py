"""Three short runs whose ``trajectory_sha256`` is committed in test/reference_shas.json.

The same scenario, parameters and pinned wheels give the same trajectory on every x86-64
machine with AVX2 and FMA (the CPUs glibc's libm picks its FMA variants on; the products
of 3-vectors avoid OpenBLAS's CPU-chosen kernels, fcp_gait_ros/core/linalg.py).  A change
of the gait, the simulation or a pinned wheel changes the hashes: regenerate the file with

    .venv/bin/python test/reference_runs.py --write

and say in the commit why the trajectories changed.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fcp_gait_ros.sim.machine import trajectory_environment

REFERENCE = Path(__file__).with_name("reference_shas.json")
DURATION_S = 5.0
#: name -> (scenario name or inline scenario, perturbation seed)
RUNS = {
    "flat": ("flat", 0),
    "turn": ({"name": "turn_5s", "duration_s": DURATION_S, "terrain": {"type": "flat"},
              "commands": [{"t": 0.0, "command": "forward"}, {"t": 1.0, "command": "left"},
                           {"t": 3.0, "command": "right"}]}, 0),
    "stairs": ("stairs", 3),
}
def run_sha(name: str) -> str:
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.core.scenario import load_scenario, parse_scenario
    from fcp_gait_ros.sim.run import run_scenario
    spec, seed = RUNS[name]
    scenario = load_scenario(spec) if isinstance(spec, str) else parse_scenario(spec, f"<{name}>")
    cfg = load_config(overrides={"sim.perturbation.seed": seed})
    return run_scenario(cfg, scenario, ticks=int(round(DURATION_S / cfg.sim.control_dt_s)),
                        keep_history=False).summary["trajectory_sha256"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help=f"write {REFERENCE.name}")
    args = ap.parse_args(argv)
    shas = {name: run_sha(name) for name in RUNS}
    out = {"duration_s": DURATION_S, "made_with": trajectory_environment(), "trajectory_sha256": shas}
    text = json.dumps(out, indent=2) + "\n"
    if args.write:
        REFERENCE.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
