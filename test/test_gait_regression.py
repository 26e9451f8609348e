"""Gait regression: short versions of the shipped scenarios (docs/results.md), direct layout.

The thresholds come from the runs of test/gait_short_runs.py with the shipped
configuration (measured values in the comments, PyBullet 3.2.7); they leave a
margin for machine noise, not for behaviour.  The direct layout gives the trajectories of
the ROS layouts bit for bit (test_launch_graph.py), so this is the default layout's gait.
The full-length runs are docs/results.md's (fcp-report --results).
"""
from __future__ import annotations

import pytest

from gait_short_runs import box_centre_x, head_where_x_reaches, run_short  # noqa: E402  (test/ is on sys.path under pytest)

pytestmark = pytest.mark.timeout(600)   # a 22 s sim run on a loaded 2-core machine


def _walks(s):
    assert not s["fallen"], s["fallen_reason"]
    assert s["coupled_swing_violations"] == 0


def test_flat_walks_straight_every_leg_stepping_relay_within_5cm():
    s = run_short("flat")                                  # 12 s
    _walks(s)
    assert s["forward_m"] >= 3.0, s["forward_m"]           # measured 5.95 m
    assert abs(s["lateral_m"]) <= 0.4, s["lateral_m"]      # -0.11 m
    assert s["steps_per_leg"]["min"] >= 5, s["steps_per_leg"]   # 7..11
    assert s["relay_error_m"]["p95"] <= 0.05, s["relay_error_m"]  # 0.036 m


def test_left_turns_left_and_right_turns_right():
    s = run_short("turn")                                  # forward 2 s, left 10 s, forward 5 s, right 10 s
    _walks(s)
    phases = {p["command"]: p for p in s["phases"]}
    assert phases["left"]["heading_change_deg"] >= 25.0, s["phases"]    # +46.4 deg
    assert phases["right"]["heading_change_deg"] <= -25.0, s["phases"]  # -99.6 deg


def test_every_trunk_climbs_the_stairs_and_none_falls():
    s = run_short("stairs")                                # 40 s; treads at 0.2, 0.4 and 0.6 m
    _walks(s)                                              # not fallen in 40 s (nor in 120 s)
    assert s["segments_on_top"] == 10, s["segments_on_top"]
    assert s["all_on_top_at_s"] <= 36.0, s["all_on_top_at_s"]           # 32.3 s
    assert s["head_max_z_m"] - s["head_z0_m"] >= 0.55, s["head_max_z_m"]  # +0.65 m


def test_head_goes_over_the_box_not_around_it():
    s = run_short("box")                                   # 12 s; box 0.15 m high, x 1.5-2.0 m, |y| < 1 m
    _walks(s)
    centre = box_centre_x()                                # 1.75 m
    x, y, _ = head_where_x_reaches(s, centre)              # the head over the box's centre line
    assert x >= centre and abs(y) <= 0.8, (x, y)           # measured y = +0.03 m: over it, not around
    assert s["forward_m"] >= 2.0, s["forward_m"]           # 3.13 m: over it, not stopped


def test_rough_ground_is_walked():
    s = run_short("rough")                                 # 12 s, seed of rough.yaml
    _walks(s)
    assert s["forward_m"] >= 2.0, s["forward_m"]           # 4.69 m
