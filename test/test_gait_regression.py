"""Gait regression: small perturbed ensembles of short runs of the shipped scenarios.

Each test runs its scenario from ``RUNS`` perturbed starts (test/ensembles.py: seeds
1..RUNS, shifted by ``FCP_TEST_SEED_OFFSET``) in the direct layout -- whose trajectories
the ROS layouts give bit for bit (test_launch_graph.py) -- and asserts what a healthy gait
does in all of them, or a success count with a margin.  The margins come from ensembles
of 10 seeds measured with the shipped configuration (``python test/ensembles.py NAME 1 11``);
each comment gives the measured range or count (seeds 1..10, the shipped configuration).
A count "k of 6" is chosen so that a
gait as good as the measured one fails it with a probability below 2 % (binomial tail at
the measured rate): the test is meant to catch a broken gait, not a seed.  The success
rates over larger families are the campaigns' (config/families/, docs/results.md).

Cost: 1158 s of sim time in all (11 ensembles of 6 runs, two at a time).
"""
from __future__ import annotations

import pytest
from ensembles import ensemble, head_where_x_reaches, phase, time_head_rises  # noqa: E402  (test/ is on sys.path)

from fcp_gait_ros.core.scenario import load_scenario

pytestmark = pytest.mark.timeout(1200)   # an ensemble on a loaded 2-core machine
RUNS = 6


def test_flat_walks_straight_every_leg_stepping_relay_within_5cm():
    runs = ensemble("flat", RUNS)                                   # 12 s each
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
        assert s["coupled_swing_violations"] == 0                   # 0 in 10
        assert s["forward_m"] >= 4.5, s["forward_m"]                # 5.31 .. 5.71 m
        assert abs(s["lateral_m"]) <= 1.2, s["lateral_m"]           # -0.23 .. -0.02 m
        assert s["steps_per_leg"]["min"] >= 4, s["steps_per_leg"]   # 6 .. 7
        assert s["relay_error_m"]["p95"] <= 0.10, s["relay_error_m"]  # 0.034 .. 0.070 m
    # relay p95 <= 5 cm in 9 of 10 (0.034 .. 0.036 m; seed 1: 0.070 m, 10 of its 186 landings
    # 9-13 cm off, one per segment from R2 at 4.5 s to L8 at 11.3 s): >= 4 of 6 fails with < 2 %
    assert sum(s["relay_error_m"]["p95"] <= 0.05 for s in runs) >= 4, [s["relay_error_m"] for s in runs]


def test_left_turns_left_and_right_turns_right():
    runs = ensemble("turn", RUNS)            # forward 2 s, left 10 s, forward 5 s, right 10 s
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
    left = [phase(s, "left")["heading_change_deg"] for s in runs]
    right = [phase(s, "right")["heading_change_deg"] for s in runs]
    between = [s["phases"][2]["heading_change_deg"] for s in runs]   # the 5 s forward phase
    # psi* turns +-57.2 deg in each 10 s phase.  Left +34.0 .. +65.5 deg, right -38.0 .. -62.7 deg;
    # the forward phase between them -2.6 .. +6.4 deg (10 of 10 each)
    assert all(h > 5.0 for h in left), left
    assert all(h < -5.0 for h in right), right
    assert all(abs(h) <= 15.0 for h in between), between
    # within +-25 % of psi*'s turn (turn_ratio, as the steering family judges it): left 8 of 10
    # (>= 3 of 6 fails with < 2 %), right 9 of 10 (seed 2 turned -38.0 deg): >= 4 of 6
    ratios = {side: [phase(s, side)["turn_ratio"] for s in runs] for side in ("left", "right")}
    assert sum(0.75 <= r <= 1.25 for r in ratios["left"]) >= 3, ratios
    assert sum(0.75 <= r <= 1.25 for r in ratios["right"]) >= 4, ratios


def test_forward_after_a_turn_holds_the_heading():
    runs = ensemble("forward_after_turn", RUNS)   # forward 2 s, left 8 s (psi* +45.8 deg), forward 8 s
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
    left = [phase(s, "left")["heading_change_deg"] for s in runs]
    assert all(h >= 10.0 for h in left), left                       # +20.3 .. +50.3 deg
    after = [s["phases"][2]["heading_change_deg"] for s in runs]     # the forward phase after the turn
    assert all(abs(h) <= 15.0 for h in after), after                # -3.7 .. +4.3 deg, 10 of 10


def test_stop_stops_and_forward_walks_again():
    runs = ensemble("stop", RUNS)                 # forward 6 s, stop 4 s, forward 3 s
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
        stop = phase(s, "stop")
        assert stop["stop_travel_m"] <= 1.0, stop                   # 0.022 .. 0.043 m (any trunk)
        assert s["phases"][2]["forward_m"] >= 0.5, s["phases"][2]   # 0.84 .. 0.99 m in 3 s
    stops = [phase(s, "stop") for s in runs]
    # every trunk within 0.3 m in 10 of 10 (0.022 .. 0.043 m): >= 4 of 6 fails with < 2 % at 9 of 10
    assert sum(p["stop_travel_m"] <= 0.3 for p in stops) >= 4, stops
    # every trunk turned <= 5 deg and was at rest (< 0.02 m/s) within 3 s in 10 of 10 (1.3 ..
    # 4.3 deg, at rest after 0.52 .. 0.58 s): >= 4 of 6 fails with < 2 % at 9 of 10
    ok = [p["stop_turn_deg"] <= 5.0 and p["stop_rest_after_s"] <= 3.0 for p in stops]
    assert sum(ok) >= 4, stops


def test_a_stop_in_a_turn_stops():
    """A stop in a right turn (the body walks rolled onto its inner side): the legs at rest
    damped with gait.kd_at_rest, those in the air put down under their tips
    (docs/paper-notes.md, "Rest damping and landing").  Without them (K_d 10 at rest,
    landing on P_new_i) 7 of the 10 seeds slid 1.3 .. 6.6 m and turned 21 .. 117 deg."""
    runs = ensemble("stop_in_turn", RUNS)       # forward 2 s, right 10 s, stop 4 s, forward 3 s
    stops = [phase(s, "stop") for s in runs]
    for s, p in zip(runs, stops):
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
        assert p["stop_travel_m"] <= 1.0, p                         # 0.025 .. 0.347 m (any trunk)
        assert s["phases"][3]["forward_m"] >= 0.3, s["phases"][3]   # 0.66 .. 0.90 m in 3 s
    # every trunk within 0.3 m in 9 of 10 (seed 3: 0.347 m): >= 4 of 6 fails with < 2 %
    assert sum(p["stop_travel_m"] <= 0.3 for p in stops) >= 4, stops
    # at rest (< 0.02 m/s) within 3 s in 8 of 10 (0.54 .. 0.63 s; seeds 3 and 10 still moving at
    # the end): >= 3 of 6 fails with < 2 %.  (Turned <= 5 deg in 4 of 10, 2.3 .. 27.4 deg: the
    # bent chain straightens; not asserted.)
    assert sum(p["stop_rest_after_s"] <= 3.0 for p in stops) >= 3, stops


def test_a_twists_linear_x_sets_the_bodys_speed():
    """/cmd_vel's linear.x is a speed (teleop_twist_keyboard's convention): the body walks
    within +-30 % of it across the speed table's range, and faster when told faster."""
    runs = ensemble("twist_speeds", RUNS)      # forward 3 s, linear.x 0.1 m/s 11 s, 0.346 m/s 8 s
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
    slow = [s["phases"][1] for s in runs]
    fast = [s["phases"][2] for s in runs]
    # the body's speed over the phase against linear.x, within +-30 %: 0.1 m/s in 10 of 10
    # (0.80 .. 1.29), 0.346 m/s in 9 of 10 (0.80 .. 1.24; seed 9: 1.54): >= 4 of 6 fails
    # with < 2 % at 9 of 10
    assert sum(0.7 <= p["speed_ratio"] <= 1.3 for p in slow) >= 4, slow
    assert sum(0.7 <= p["speed_ratio"] <= 1.3 for p in fast) >= 4, fast
    # faster when told faster, in every run: 2.2 .. 4.9 times the 0.1 m/s phase's speed
    assert all(f["speed_mps"] >= 1.5 * w["speed_mps"] for w, f in zip(slow, fast)), (slow, fast)


def test_a_twists_angular_z_sets_the_turn_rate():
    """/cmd_vel's angular.z is a turn rate (teleop_twist_keyboard's convention) within what
    the body turns at (about 0.1 rad/s at 0.3 m/s; docs/paper-notes.md, "How fast the body
    turns"): every phase turns the way it is told, twice the rate turns faster, and
    +-0.1 rad/s turns within +-25 % of it in a fair share of the phases (about half of
    them, measured)."""
    runs = ensemble("twist_turns", RUNS)   # forward 2 s; linear.x 0.3 m/s, angular.z 0.05 / 0.1 / -0.1 rad/s, 7 s each
    for s in runs:
        assert not s["fallen"], s["fallen_reason"]                  # 10 of 10 standing
    gentle, fast, back = ([s["phases"][k] for s in runs] for k in (1, 2, 3))
    # the way it is told, in every run: 30 of 30 phases (0.05 rad/s: +1.1 .. +4.3 deg/s,
    # 0.1: +2.1 .. +8.9, -0.1: -2.4 .. -6.2)
    assert all(p["heading_change_deg"] > 0.0 for p in gentle + fast), (gentle, fast)
    assert all(p["heading_change_deg"] < 0.0 for p in back), back
    # told twice the rate, at least 1.3 times as fast: 9 of 10 (1.6 .. 5.8; seed 3: 0.48):
    # >= 4 of 6 fails with < 2 %
    assert sum(f["turn_rate_deg_s"] >= 1.3 * g["turn_rate_deg_s"] for g, f in zip(gentle, fast)) >= 4, (gentle, fast)
    # at +-0.1 rad/s within +-25 % of angular.z (the turn ratio against psi*, which moves at
    # angular.z): 11 of 20 phases (0.37 .. 1.56): >= 3 of 12 fails with < 1 %
    assert sum(0.75 <= p["turn_ratio"] <= 1.25 for p in fast + back) >= 3, (fast, back)


def test_the_head_climbs_the_stairs():
    runs = ensemble("stairs", RUNS)                                 # 20 s; treads at 0.2, 0.4, 0.6 m
    for s in runs:
        t = time_head_rises(s, 0.25)                                # onto the first tread
        assert t is not None and t <= 8.0, t                        # 10 of 10, at 4.3 .. 5.7 s
    # onto the second tread (0.35 m above the start) within 15 s: 10 of 10 (6.7 .. 11.5 s):
    # >= 4 of 6 fails with < 2 % at a rate of 0.9
    second = [time_head_rises(s, 0.35) for s in runs]
    assert sum(t is not None and t <= 15.0 for t in second) >= 4, second
    # onto the top tread (0.55 m) within 20 s: 10 of 10 (9.4 .. 16.6 s): >= 4 of 6
    top = [time_head_rises(s, 0.55) for s in runs]
    assert sum(t is not None for t in top) >= 4, top


def test_the_head_climbs_stairs_with_short_treads():
    """The stairs family's cell rise 0.15 m, run 0.8 m (shorter treads than the shipped
    1.0 m, where the family's stalls are): the head onto the second tread."""
    runs = ensemble("stairs_short_treads", RUNS)                    # 15 s; treads at 0.15, 0.3, 0.45 m
    times = [time_head_rises(s, 0.25) for s in runs]
    # within 12 s: 10 of 10 (seeds 1..10, at 3.1 .. 8.7 s); >= 4 of 6 fails with < 2 %
    # at a rate of 0.9
    assert sum(t is not None and t <= 12.0 for t in times) >= 4, times
    # standing: 10 of 10; the head trunk leans on a tread it climbs onto for up to 1.8 s
    # (trunk_leaning_s), which the fall check tells from lying
    assert sum(not s["fallen"] for s in runs) >= 4, [s["fallen_reason"] for s in runs]


def test_head_goes_over_the_box_not_around_it():
    runs = ensemble("box", RUNS)                  # 12 s; box 0.15 m high, x 1.95-2.55 m, |y| < 1 m
    centre = float(load_scenario("box").terrain.position_m[0])      # 2.25 m
    standing = [s for s in runs if not s["fallen"]]
    # 10 of 10 standing (seeds 1..10; the 0.5 m deep box before it: 19 of 20): >= 4 of 6
    assert len(standing) >= 4, [s["fallen_reason"] for s in runs if s["fallen"]]
    for s in standing:
        x, y, _ = head_where_x_reaches(s, centre)                   # the head over the centre line
        assert x >= centre and abs(y) <= 0.5, (x, y)
        assert s["forward_m"] >= 2.0, s["forward_m"]                # 3.47 .. 4.85 m in 10


def test_rough_ground_is_walked():
    runs = ensemble("rough", RUNS)               # 12 s, rough.yaml's 40 m x 12 m heightfield (+-0.05 m)
    standing = [s for s in runs if not s["fallen"]]
    for s in standing:
        assert s["forward_m"] >= 2.5, s["forward_m"]                # 3.30 .. 4.36 m
    # standing after 12 s: 10 of 10 (the head trunk leaning on a bump for 0.3 .. 0.9 s);
    # >= 4 of 6 fails with < 2 % at a rate of 0.9
    assert len(standing) >= 4, [s["fallen_reason"] for s in runs]
