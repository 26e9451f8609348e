"""fcp-launch --record: the recorder runs as its own process from before the first tick,
so the bag holds every tick of every lockstep topic, /clock and the teleop input.  The run
publishes every neighbour message every tick (sim.lockstep_messages: every_tick), so each
topic's count is known: the default sends Contact and In-Mode-4 only when they change.
The fore position rides in the commands (sim.fore_position: in_command): no position topic."""
from __future__ import annotations

import json
import sys

import pytest

pytestmark = pytest.mark.ros

TICKS = 30


def test_record_holds_every_tick(procs, tmp_path):
    bag = tmp_path / "run.mcap"
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--duration", TICKS * 0.01, "--run-dir",
                                  tmp_path / "run", "--record", bag, "--quiet",
                                  "--param", "sim.lockstep_messages:=every_tick", name="launch", timeout=170)
    assert launcher.wait(170) == 0, launcher.output()
    info = procs.start([sys.executable, "-m", "fcp_gait_ros.bag", "info", bag, "--json"], name="info", timeout=60)
    assert info.wait(60) == 0, info.output()
    data = json.loads(info.output())
    assert data["complete"]
    counts = {t["topic"]: t["count"] for t in data["topics"]}
    for topic in ("/clock", "/fcp/steering", "/fcp/leg_L1/state", "/fcp/leg_R10/command",
                  "/fcp/leg_L5/command", "/fcp/leg_R2/contact", "/fcp/leg_L7/in_mode_4"):
        assert counts.get(topic) == TICKS, (topic, counts.get(topic))
    assert "/fcp/leg_L5/position" not in counts
    assert counts.get("/fcp/teleop") == 1                 # the scenario's t=0 command
    assert (tmp_path / "run" / "logs" / "recorder.log").is_file()
