"""fcp-campaign in a ROS layout (docs/campaigns.md, "Layouts"): one short processes run
through the campaign, as the fault families run theirs.

The campaign runs as a child of the test (``procs``: its own process group, stopped by
PID, a deadline); it starts ``fcp-launch --layout processes`` as its own child with the
run's scenario file, the overrides as ``--param``, a ROS domain of its own (101..199, never
the test session's) and ``--record``.  The run, 2.5 s on flat ground, holds both planned
faults a campaign floor is made of: kill -9 of leg L5 at 0.6 s (restarted, it rejoins at
1.1 s) and kill -9 of the recorder at 1.5 s (restarted into a new bag; the cut one --
by then several seconds of wall time, so it has complete chunks -- recovered and read
with rosbags).  With ``compare_direct`` the same spec also runs in the
direct layout: the record holds both shas, which must be equal, and the cell counts it.
Nothing here asserts a wall time (how fast the node came back, how much of the bag was
lost): those are the floors the families measure, not a property of the code -- so the
test also gives the run the campaign's own wall-clock limit (start-up included), not
pytest.ini's 120 s: a slow machine is not a failure, and a run that stalls ends as the
campaign's recorded error (after the launcher's own 120 s start-up limit, which names
the nodes it waited for), shown with the end of its launcher's and nodes' logs.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import yaml

from fcp_gait_ros.campaign.launcher import STOP_GRACE_S, default_timeout_s
from fcp_gait_ros.launch.supervisor import tail

pytestmark = pytest.mark.ros

FAMILY = {
    "name": "launched",
    "description": "one processes run through the campaign (test)",
    "base": "flat", "duration_s": 2.5, "layout": "processes", "record": True, "compare_direct": True,
    "params": {"sim.command_deadline_s": 10.0, "sim.neighbour_deadline_s": 10.0},   # rosproc.LOCKSTEP_ARGS
    "grid": {"faults": [[{"t": 0.6, "fault": "kill", "node": "L5", "rejoin_after_s": 0.5},
                         {"t": 1.5, "fault": "kill", "node": "recorder"}]]},
    "repeats": 1,
    "success": {"not_fallen": True, "equal_to_direct": True},
    "metrics": ["forward_m", "faults[0].wall_out_s", "recovered_bags[0].lost_s"],
}

#: wall seconds the campaign may take: the launched run (25-45 s on an idle 2-core machine,
#: 70 s with a second graph running) within the campaign's limit, the stop of a run over
#: it, and the direct run (5 s)
CAMPAIGN_S = default_timeout_s(FAMILY["duration_s"]) + sum(STOP_GRACE_S) + 15.0


def _logs_of(out: Path) -> str:
    """The end of the campaign's run logs, for a failure message: the launcher's and the
    simulator's last lines, each other node's last line (where a stalled run waited)."""
    logs = sorted(out.glob("runs/*/launcher.log")) + sorted(out.glob("runs/*/logs/*.log"))
    return "\n".join(f"-- {log.relative_to(out)}:\n" + tail(log, 15 if log.name in ("launcher.log", "sim.log") else 1)
                     for log in logs) or f"no logs under {out}"


@pytest.mark.timeout(CAMPAIGN_S + 30.0)
def test_a_processes_run_through_the_campaign_equals_direct_and_reports_its_faults(procs, tmp_path):
    family = tmp_path / "launched.yaml"
    family.write_text(yaml.safe_dump(FAMILY, sort_keys=False))
    out = tmp_path / "out"
    campaign = procs.start_module("fcp_gait_ros.campaign.cli", family, "--out", out, "--quiet",
                                  name="campaign", timeout=CAMPAIGN_S)
    try:
        rc = campaign.wait(CAMPAIGN_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"fcp-campaign did not end within {CAMPAIGN_S:g} s:\n{campaign.output()}\n{_logs_of(out)}")
    err = campaign.output()
    assert rc == 0, f"{err}\n{_logs_of(out)}"
    assert "family 'launched' (layout processes, compared with direct)" in err
    (rec,) = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert rec["status"] == "ok" and rec["layout"] == "processes" and rec["exit_code"] == 0, rec
    assert rec["domain_id"] in range(101, 200) and rec["seed"] == 1
    s = rec["summary"]
    assert s["layout"] == "processes" and s["ticks"] == rec["ticks"] == 250 and not s["fallen"]
    # the same trajectory as the direct layout's for the same fault entries
    assert rec["direct"]["status"] == "ok"
    assert rec["direct"]["trajectory_sha256"] == s["trajectory_sha256"] and rec["equal_to_direct"] is True
    assert rec["success"] is True and rec["failed"] == []
    # the killed leg: restarted, back at its planned tick, the wall time it was out
    leg = next(f for f in s["faults"] if f["node"] == "leg_L5")
    assert (leg["tick_failed"], leg["tick_rejoined"], leg["missed_ticks"]) == (60, 110, 50)
    assert leg["wall_out_s"] > 0
    assert {r["node"] for r in s["restarts"]} == {"/fcp/leg_L5", "/fcp_bag_recorder"}
    # the recorder's cut bag: recovered, read by rosbags, its loss measured in sim time
    (bag,) = s["recovered_bags"]
    assert "error" not in bag, bag
    kill = next(a for a in s["fault_actions"] if a["node"] == "recorder" and a["action"] == "kill")
    assert kill["tick"] >= 151 and bag["killed_at_s"] == pytest.approx(kill["tick"] * 0.01)
    assert bag["rosbags_messages"] == bag["messages"] > 0
    assert 0.0 <= bag["last_message_s"]
    assert bag["lost_s"] == pytest.approx(bag["killed_at_s"] - bag["last_message_s"], abs=1e-3)
    run_dir = out / "runs" / rec["run_id"]
    assert rec["run_dir"] == str(run_dir)
    assert yaml.safe_load((run_dir / "scenario.yaml").read_text())["faults"] == FAMILY["grid"]["faults"][0]
    assert (run_dir / "launcher.log").is_file() and (run_dir / "run.recovered.mcap").is_file()
    # the aggregate counts the comparison and reports the fault metrics
    (cell,) = json.loads((out / "cells.json").read_text())["cells"]
    assert cell["equal_to_direct"] == {"equal": 1, "compared": 1} and cell["successes"] == 1
    assert cell["metrics"]["faults[0].wall_out_s"]["median"] == leg["wall_out_s"]
    assert cell["metrics"]["recovered_bags[0].lost_s"]["n"] == 1
    assert "| equal to direct |" in (out / "cells.md").read_text()
