"""The graph run by fcp-launch, and the equivalence of the layouts.

One scenario on flat ground with teleop commands at t = 0 and three more during the run
(so the launcher's schedule is exercised: one within the first ticks, sent before the
start, two sent during the run), 8 s of sim time (paced to the wall clock in the ROS layouts), run once per
layout (module-scoped; ``groups:4`` is the processes layout with four leg nodes per process):

* the ROS layouts: every node comes up, fcp-graph-check passes while it runs, the run
  folder holds a log per node, the summary and the history;
* the head moves forward in those 8 s (nothing more is asked of the gait, which is
  still being tuned);
* EQUIVALENCE: ``processes``, ``groups:4``, ``single-process`` and ``direct`` give the same
  ``trajectory_sha256`` -- every trunk pose of every tick bit-identical -- from a
  perturbed start (``--perturb-seed``), with the
  simulator rendering snapshots during the run (``--snapshot-times``) in every layout,
  so rendering is shown not to change the trajectory either.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosproc import LOCKSTEP_ARGS

#: the module's fixture runs all four layouts in the first test's setup: 71 s on an idle
#: 2-core machine, more than half of pytest.ini's 120 s; each launcher has its own limit
pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

#: Long enough, paced to the wall clock in the ROS layouts (--realtime, which does not change
#: the lockstep trajectory), that fcp-graph-check -- a new process that must discover 22
#: nodes -- sees the graph before the run ends (a 2.5 s run as fast as possible had ended
#: once in a CI dry run: "0 nodes").
DURATION_S = 8.0
SCENARIO = """\
name: flat_steer
description: flat ground, forward, short turns, a Twist, stop, a Twist (test of the layouts)
duration_s: 30.0
terrain:
  type: flat
commands:
  - {t: 0.0, command: forward}
  - {t: 0.05, command: right}
  - {t: 0.8, command: left}
  - {t: 1.6, command: forward}
  - {t: 2.4, twist: {linear_x: 0.2, angular_z: -0.1}}
  - {t: 4.0, command: stop}
  - {t: 5.0, twist: {linear_x: 0.3, angular_z: 0.0}}
"""
LAYOUTS = ("processes", "groups:4", "single-process", "direct")
SNAPSHOT_TIMES = "0,4"
#: the layouts must agree on a perturbed start too (every node gets the seed as a parameter)
PERTURB_SEED = 7


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "flat_steer.yaml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def runs(mprocs, scenario_file, tmp_path_factory):
    """layout -> {"summary", "run_dir", "output", "graph_check": (rc, output) or None}."""
    out = {}
    for layout in LAYOUTS:
        run_dir = tmp_path_factory.mktemp(f"run-{layout.replace(':', '')}")
        summary = run_dir / "copy" / "summary.json"
        pace = ["--realtime"] if layout != "direct" else []
        launcher = mprocs.start_module("fcp_gait_ros.launch.cli", "--layout", layout, "--scenario", scenario_file,
                                       "--duration", DURATION_S, "--run-dir", run_dir, "--summary", summary,
                                       "--snapshot-times", SNAPSHOT_TIMES, "--perturb-seed", PERTURB_SEED,
                                       *pace, *LOCKSTEP_ARGS,
                                       name=f"launch-{layout}",
                                       timeout=180)
        check = None
        if layout != "direct":
            launcher.wait_for_output("nodes up and matched", timeout=120)
            gc = mprocs.start_module("fcp_gait_ros.ros.graph_check", "--timeout", "20", name=f"check-{layout}",
                                     timeout=60)
            rc = gc.wait(60)
            check = (rc, gc.output())
        rc = launcher.wait(180)
        out[layout] = {"rc": rc, "run_dir": run_dir, "output": launcher.output(), "graph_check": check,
                       "summary": json.loads(summary.read_text()) if summary.is_file() else None}
    return out


@pytest.mark.parametrize("layout", LAYOUTS)
def test_run_completes_and_writes_its_folder(runs, layout):
    r = runs[layout]
    assert r["rc"] == 0, r["output"]
    s = r["summary"]
    assert s is not None and s["layout"] == layout and s["scenario"] == "flat_steer"
    assert s["perturb_seed"] == PERTURB_SEED
    assert s["ticks"] == int(DURATION_S / 0.01) and abs(s["sim_time_s"] - DURATION_S) < 0.011
    assert s["deadline_misses"] == 0
    assert json.loads((r["run_dir"] / "summary.json").read_text())["trajectory_sha256"] == s["trajectory_sha256"]
    assert (r["run_dir"] / "history.npz").is_file()
    with np.load(r["run_dir"] / "snapshots.npz") as snaps:     # rendered by the simulator
        assert list(snaps["times_s"]) == [0.0, 4.0]
        assert snaps["images"].shape[0] == 2 and snaps["images"].std() > 10
    if layout == "processes":
        logs = {p.stem for p in (r["run_dir"] / "logs").glob("*.log")}
        assert {"sim", "operator"} | {f"leg_{s}{i}" for i in range(1, 11) for s in "LR"} <= logs
        assert "up: segment 3, side L" in (r["run_dir"] / "logs" / "leg_L3.log").read_text()
    if layout == "groups:4":                # 20 legs in 5 processes of consecutive legs
        logs = {p.stem for p in (r["run_dir"] / "logs").glob("leg_*.log")}
        assert logs == {"leg_L1-R1-L2-R2", "leg_L3-R3-L4-R4", "leg_L5-R5-L6-R6", "leg_L7-R7-L8-R8",
                        "leg_L9-R9-L10-R10"}
        assert "up: segment 3, side L" in (r["run_dir"] / "logs" / "leg_L3-R3-L4-R4.log").read_text()
    if layout == "single-process":
        assert (r["run_dir"] / "logs" / "single-process.log").is_file()


@pytest.mark.parametrize("layout", ["processes", "groups:4", "single-process"])
def test_all_nodes_up_and_graph_is_decentralised(runs, layout):
    r = runs[layout]
    assert "all 22 nodes up and matched" in r["output"]
    rc, text = r["graph_check"]
    assert rc == 0, text
    assert "PASS: 20 leg nodes" in text
    assert "/fcp/leg_R10" in text and "/fcp/simulator" in text and "/fcp/operator" in text


@pytest.mark.parametrize("layout", LAYOUTS)
def test_the_head_moves_forward(runs, layout):
    s = runs[layout]["summary"]
    assert s["forward_m"] > 0.0, s


def test_layouts_are_bit_identical(runs):
    shas = {layout: runs[layout]["summary"]["trajectory_sha256"] for layout in LAYOUTS}
    assert len(set(shas.values())) == 1, shas
    for layout in ("processes", "groups:4", "single-process"):
        s = runs[layout]["summary"]
        assert s["schedule_slips"] == 0, s.get("schedule_slip_notes")
    # the same phases (the teleop schedule took effect at the same ticks)
    phases = {layout: runs[layout]["summary"]["phases"] for layout in LAYOUTS}
    assert phases["processes"] == phases["groups:4"] == phases["single-process"] == phases["direct"]
    assert [p["command"] for p in phases["direct"]] == ["forward", "right", "left", "forward", "twist:0.2,-0.1",
                                                        "stop", "twist:0.3,0.0"]
