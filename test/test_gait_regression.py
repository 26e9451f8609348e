"""Gait regression: short versions of the shipped scenarios (issue 6), direct layout.

The thresholds come from the runs of test/gait_short_runs.py with the shipped
configuration (the climbing run: config/climbing.yaml over it; measured values in the
comments, 2026-12-15, PyBullet 3.2.7); they leave a
margin for machine noise, not for behaviour.  The direct layout gives the trajectories of
the ROS layouts bit for bit (test_launch_graph.py), so this is the default layout's gait.
The full-length runs are docs/results.md's (fcp-report --results).
"""
from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from gait_short_runs import run_short  # noqa: E402  (test/ is on sys.path under pytest)

pytestmark = pytest.mark.timeout(600)   # a 22 s sim run on a loaded 2-core machine


def _walks(s):
    assert not s["fallen"], s["fallen_reason"]
    assert s["coupled_swing_violations"] == 0


def test_flat_walks_straight_every_leg_stepping_relay_within_5cm():
    s = run_short("flat")                                  # 12 s
    _walks(s)
    assert s["forward_m"] >= 3.0, s["forward_m"]           # measured 4.07 m
    assert abs(s["lateral_m"]) <= 0.4, s["lateral_m"]      # -0.00 m
    assert s["steps_per_leg"]["min"] >= 5, s["steps_per_leg"]   # 7..11
    assert s["relay_error_m"]["p95"] <= 0.05, s["relay_error_m"]  # 0.046 m


def test_left_turns_left_and_right_turns_right():
    s = run_short("turn")                                  # forward 2 s, left 10 s, right 10 s
    _walks(s)
    phases = {p["command"]: p for p in s["phases"]}
    assert phases["left"]["heading_change_deg"] >= 25.0, s["phases"]    # +68.6 deg
    assert phases["right"]["heading_change_deg"] <= -25.0, s["phases"]  # -65.3 deg


def test_head_climbs_the_first_two_steps_of_the_stairs():
    s = run_short("stairs")                                # 12 s; treads at 0.2 and 0.4 m
    assert s["coupled_swing_violations"] == 0
    assert "upside down" not in str(s["fallen_reason"]), s["fallen_reason"]
    assert s["head_max_z_m"] - s["head_z0_m"] >= 0.3, s["head_max_z_m"]   # +0.33 m


@pytest.mark.xfail(strict=True, reason="known failure of the stairs floor with the shipped "
                   "configuration (docs/tuning.md): the chain pushes the stalled head sideways at "
                   "the second riser and the head trunk rests on its edge")
def test_head_does_not_lie_on_the_stairs():
    s = run_short("stairs")                                # fallen at 10.7 s (trunk_1 on the edge)
    assert not s["fallen"], s["fallen_reason"]


def test_climbing_overlay_gets_every_trunk_on_top_of_the_stairs():
    """config/climbing.yaml: load sharing, compliant tips, k_y 600, k_p 300, L_z 0.45."""
    s = run_short("climbing")                              # 40 s of the stairs run
    _walks(s)                                              # not fallen in 40 s (nor in 120 s)
    assert s["segments_on_top"] == 10, s["segments_on_top"]
    assert s["all_on_top_at_s"] <= 36.0, s["all_on_top_at_s"]   # 32.7 s


def test_head_gets_on_top_of_the_box():
    s = run_short("box")                                   # 12 s; box 0.15 m high
    _walks(s)
    assert s["head_max_z_m"] - s["head_z0_m"] >= 0.12, s["head_max_z_m"]  # +0.24 m
    assert s["forward_m"] >= 2.0, s["forward_m"]           # 3.28 m: over it, not stopped


def test_rough_ground_is_walked():
    s = run_short("rough")                                 # 12 s, seed of rough.yaml
    _walks(s)
    assert s["forward_m"] >= 2.0, s["forward_m"]           # 3.25 m
