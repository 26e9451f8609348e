"""The direct-layout profile of docs/speed.md (fcp_gait_ros.bench.tickprofile): a short
run gives every part of a tick with sane values; no speed thresholds."""
from __future__ import annotations

from fcp_gait_ros.bench import cli
from fcp_gait_ros.bench.tickprofile import PARTS, profile_direct


def test_profile_direct_parts():
    r = profile_direct(ticks=5, segments=3, warmup=2)
    assert r["ticks"] == 5 and r["segments"] == 3 and r["wall_ms_per_tick_unprofiled"] > 0
    parts = {p["part"].strip(): p for p in r["parts"]}
    assert len(parts) == len(PARTS)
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
