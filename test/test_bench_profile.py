"""The profiles of docs/speed.md: the direct layout's (fcp_gait_ros.bench.tickprofile) and
the single-process layout's (fcp_gait_ros.bench.rosprofile); a short run gives every part
of a tick with sane values; no speed thresholds."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from fcp_gait_ros.bench import cli, rosprofile
from fcp_gait_ros.bench.rosprofile import DIRECT_PARTS, PARTS
from fcp_gait_ros.bench.tickprofile import PARTS as DIRECT_LOOP_PARTS
from fcp_gait_ros.bench.tickprofile import profile_direct


def test_profile_direct_parts():
    r = profile_direct(ticks=5, segments=3, warmup=2)
    assert r["ticks"] == 5 and r["segments"] == 3 and r["wall_ms_per_tick_unprofiled"] > 0
    parts = {p["part"].strip(): p for p in r["parts"]}
    assert len(parts) == len(DIRECT_LOOP_PARTS)
    tick = parts["tick (DirectLoop.step)"]
    assert tick["calls_per_tick"] == 1.0 and tick["ms_per_tick"] > 0
    assert parts["2N LegController.step"]["calls_per_tick"] == 6.0          # 2N legs, N = 3
    steps = parts["PyBullet stepSimulation"]
    assert steps["calls_per_tick"] == 10.0                                    # 10 ms tick of 1 ms steps
    assert 0 < steps["ms_per_tick"] <= tick["ms_per_tick"]
    assert r["own_time"] and all(f["own_ms_per_tick"] >= 0 for f in r["own_time"])


def test_bad_segments_are_a_usage_error(capsys):
    # N > 12 is no error any more (it runs with sim.structure: segments); bad lists are
    assert cli.main(["--segments", "5,x", "--no-physics"]) == 2
    assert "--segments takes comma-separated integers" in capsys.readouterr().err
    assert cli.main(["--segments", "1", "--no-physics"]) == 2
    assert "--segments must be integers >= 2" in capsys.readouterr().err


@pytest.mark.ros
def test_profile_single_process_times_every_part_of_each_tick(ros_env, tmp_path):
    """The single-process breakdown (fcp_gait_ros.bench.rosprofile): every part timed
    once per call it has per tick, the parts adding up to the tick loop, and the wrappers
    gone afterwards; no speed thresholds."""
    out = tmp_path / "profile.json"
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bench.rosprofile", "--duration", "0.5",
                           "--segments", "3", "--json", str(out)],
                          env=ros_env, cwd=tmp_path, capture_output=True, text=True, timeout=110)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(out.read_text())
    assert r["ticks"] == 50 and r["segments"] == 3
    assert set(r["ms_per_tick"]) == set(PARTS) and all(v >= 0 for v in r["ms_per_tick"].values())
    calls = r["calls_per_tick"]
    assert calls["advance"] == 1.0 and calls["leg_states"] == 1.0
    assert calls["controllers"] == 6.0                    # 2N legs, N = 3
    assert calls["legs_python"] >= 6.0                    # at least each leg's own state
    assert calls["sim_python"] >= 1.0 + 6.0               # the tick's start and 2N commands
    assert calls["publish"] >= 6.0 + 6.0 + 1.0            # 2N states, 2N commands, /clock
    assert calls["executor"] == r["spin_once_calls_per_tick"] >= calls["legs_python"]
    assert r["total_ms_per_tick"] == pytest.approx(sum(r["ms_per_tick"].values()), abs=0.01)
    direct = sum(r["ms_per_tick"][p] for p in DIRECT_PARTS)
    assert r["ros_ms_per_tick"] == pytest.approx(r["total_ms_per_tick"] - direct, abs=0.01)
    assert 0 < r["direct_share"] < 1
    assert "ROS layer:" in proc.stdout and "Publisher.publish" in proc.stdout


def test_the_profile_timers_charge_each_part_its_own_time_and_are_removed():
    clock = rosprofile._Clock()
    inner = clock.wrap("publish", lambda: time.sleep(0.02))
    outer = clock.wrap("legs_python", lambda: (time.sleep(0.01), inner()))
    outer()                                               # not counted before the start
    assert clock.calls["legs_python"] == 0
    clock.start()
    outer()
    assert clock.calls == {**dict.fromkeys(clock.calls, 0), "legs_python": 1, "publish": 1}
    assert 0.009 < clock.own["legs_python"] < 0.018 and 0.019 < clock.own["publish"] < 0.03
    before = {name: getattr(rosprofile.leg_node.LegNode, name) for name in ("_offer",)}
    with rosprofile._timers(rosprofile._Clock()):
        assert rosprofile.leg_node.LegNode._offer is not before["_offer"]
    assert rosprofile.leg_node.LegNode._offer is before["_offer"]
