"""The heading tracker (core/steering.py) and the operator's Twist mapping (core/operator_logic.py)."""
from __future__ import annotations

import math

import pytest

from fcp_gait_ros.core.config import load_config, replace_flat
from fcp_gait_ros.core.messages import AllocationMode, Command
from fcp_gait_ros.core.operator_logic import Operator, Rejected, TwistInput, parse_input, parse_twist_text, twist_text
from fcp_gait_ros.core.steering import (
    HeadingTracker,
    TrackerGains,
    delta_to_speed,
    side_deltas,
    speed_to_delta,
    twist_targets,
    wrap,
)

CFG = load_config()
DT = CFG.sim.control_dt_s
GAINS = TrackerGains(kp_m_per_rad=0.02, kd_m_s_per_rad=0.0, kff_m_s_per_rad=0.0, max_asymmetry_m=0.006,
                     min_propulsion_m=0.001, max_propulsion_m=0.016, rate_filter_s=0.0, max_error_rad=0.5)


def test_wrap_keeps_angles_in_minus_pi_to_pi():
    assert wrap(math.pi) == pytest.approx(math.pi)
    assert wrap(-math.pi) == pytest.approx(math.pi)          # (-pi, pi]
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap(-7.0) == pytest.approx(-7.0 + 2 * math.pi)
    assert wrap(0.25) == 0.25


def test_a_new_command_latches_psi_star_at_the_own_yaw_and_a_turn_rate_moves_it():
    t = HeadingTracker(GAINS, DT)
    t.command(sequence=1, yaw=0.3, turn_rate=0.1)
    assert t.reference == pytest.approx(0.3)                 # latched, not moved on the latch tick
    for _ in range(100):
        t.command(sequence=1, yaw=5.0, turn_rate=0.1)        # the yaw no longer matters
    assert t.reference == pytest.approx(0.3 + 0.1 * 100 * DT)
    t.command(sequence=2, yaw=-0.2, turn_rate=0.0)           # forward: latched where the head is
    assert t.reference == pytest.approx(-0.2)


def test_psi_star_wraps_around_180_deg_and_the_error_takes_the_short_way():
    t = HeadingTracker(GAINS, DT)
    t.command(1, math.radians(179.5), 0.0)
    for _ in range(20):                                      # 0.1 rad/s x 0.2 s = 1.15 deg further left
        t.command(1, 0.0, 0.1)
    assert -math.pi < t.reference < -math.radians(179.0)     # passed +180 deg: now just above -180
    # the head at +179 deg is 1.6 deg right of psi* (not 358 deg left)
    assert t.error(math.radians(179.0)) == pytest.approx(math.radians(179.5) + 0.02 - math.radians(179.0))
    assert t.error(math.radians(-179.0)) < 0                 # a head past psi* must turn back right


@pytest.mark.parametrize("error_deg, left_larger", [(+10.0, False), (-10.0, True)])
def test_an_error_to_the_left_pushes_the_right_side_further(error_deg, left_larger):
    """V.B's lever: psi* to the left (e > 0) -> Delta_1,right > Delta_1,left."""
    t = HeadingTracker(GAINS, DT)
    t.command(1, math.radians(error_deg), 0.0)
    left, right = t.step(1, 0.0, 0.008, 0.0)
    assert (left > right) == left_larger
    assert (left + right) / 2 == pytest.approx(0.008)        # the speed part is kept


def test_rate_damping_and_feed_forward_signs():
    gains = TrackerGains(0.0, 0.02, 0.04, 0.01, 0.0, 0.02, 0.0, 0.5)
    t = HeadingTracker(gains, DT)
    t.command(1, 0.0, 0.0)
    t.sense(0.0)
    t.sense(0.001)                                           # turning left at 0.1 rad/s, no rate wanted
    assert t.yaw_rate == pytest.approx(0.1)
    assert t.asymmetry(0.001, 0.0) == pytest.approx(-0.002)  # damping: push toward the right
    assert t.asymmetry(0.001, 0.1) == pytest.approx(0.004)   # wanted: only the feed-forward is left


def test_limits_asymmetry_sides_and_rest():
    assert side_deltas(0.008, 0.05, GAINS) == pytest.approx((0.002, 0.014))   # |u| <= max_asymmetry_m
    assert side_deltas(0.012, 0.006, GAINS) == pytest.approx((0.006, 0.016))  # <= max_propulsion_m
    assert side_deltas(0.003, -0.006, GAINS) == pytest.approx((0.006, 0.001))  # |u| <= Delta, >= min
    assert side_deltas(0.0, 0.006, GAINS) == (0.0, 0.0)                        # at rest: no turn on the spot
    t = HeadingTracker(GAINS, DT)
    t.command(1, 2.0, 0.0)
    left, right = t.step(1, 0.0, 0.008, 0.0)                 # error clipped to max_error_rad
    assert right - left == pytest.approx(2 * min(0.006, 0.02 * 0.5))


def test_speed_table_interpolates_clamps_and_inverts():
    speeds, deltas = (0.1, 0.2, 0.4), (0.002, 0.004, 0.006)
    assert speed_to_delta(0.0, speeds, deltas) == 0.0
    assert speed_to_delta(-1.0, speeds, deltas) == 0.0
    assert speed_to_delta(0.05, speeds, deltas) == 0.002     # below the range: the slowest walk
    assert speed_to_delta(0.3, speeds, deltas) == pytest.approx(0.005)
    assert speed_to_delta(9.0, speeds, deltas) == 0.006      # above: the fastest
    values = [speed_to_delta(v / 100, speeds, deltas) for v in range(10, 41)]
    assert values == sorted(values)
    assert delta_to_speed(0.005, speeds, deltas) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="increase strictly"):
        speed_to_delta(0.1, (0.2, 0.1), deltas[:2])


LIMITS = dict(deadband=0.05, max_linear=0.3, max_angular=0.25, reject_linear=5.0, reject_angular=5.0,
              min_speed=0.075, turn_speed=0.3)


@pytest.mark.parametrize("twist, expected", [
    ((0.2, 0.0), (0.2, 0.0)),            # proportional
    ((0.2, 0.1), (0.2, 0.1)),
    ((0.2, -0.2), (0.2, -0.2)),
    ((1.0, 0.0), (0.3, 0.0)),            # clamped to the gait's range
    ((0.06, 0.0), (0.075, 0.0)),
    ((0.2, 1.0), (0.2, 0.25)),
    ((0.0, 0.0), (0.0, 0.0)),            # 0/0: rest
    ((0.04, 0.04), (0.0, 0.0)),          # dead band
    ((-0.3, 0.0), (0.0, 0.0)),           # no walking backward: rest
    ((0.0, 0.1), (0.3, 0.1)),            # a turn on the spot walks at turn_speed
])
def test_twist_targets(twist, expected):
    assert twist_targets(*twist, **LIMITS) == pytest.approx(expected)


@pytest.mark.parametrize("twist", [(math.nan, 0.0), (0.1, math.inf), (-math.inf, 0.0), (6.0, 0.0), (0.1, -50.0)])
def test_bad_twists_are_rejected(twist):
    from fcp_gait_ros.core.steering import TwistRejected
    with pytest.raises(TwistRejected):
        twist_targets(*twist, **LIMITS)


def test_operator_twist_is_proportional_and_a_bad_twist_keeps_the_last_command():
    op = Operator(CFG)
    assert op.handle_twist(0.15, 0.1)
    s = op.steering(5)
    table = CFG.gait.steering
    assert s.propulsion_distance_left == s.propulsion_distance_right == pytest.approx(
        speed_to_delta(0.15, table.speed_table_mps, table.speed_table_delta_m))
    assert s.turn_rate == pytest.approx(0.1) and s.command is Command.LEFT
    assert s.allocation is (AllocationMode.LEFT if table.turn_allocation else AllocationMode.FORWARD)
    seq = op.sequence
    for bad in [(math.nan, 0.0), (0.1, math.inf), (100.0, 0.0)]:
        with pytest.raises(Rejected):
            op.handle_twist(*bad)
    assert (op.sequence, op.speed, op.rate) == (seq, 0.15, 0.1)
    assert not op.handle_twist(0.15, 0.1)                    # the same Twist again changes nothing
    assert op.handle_twist(0.0, 0.0) and op.command is Command.STOP
    assert op.steering(6).propulsion_distance_left == 0.0


def test_operator_words_are_shortcuts_for_the_default_speed_and_rate():
    op = Operator(CFG)
    op.handle_word("left")
    assert (op.speed, op.rate) == (CFG.operator.default_speed_mps, CFG.gait.steering.turn_rate_rad_per_s)
    op.handle_word("right")
    assert op.rate == -CFG.gait.steering.turn_rate_rad_per_s
    op.handle_word("stop")
    assert (op.speed, op.rate, op.command) == (0.0, 0.0, Command.STOP)


def test_paper_operator_keeps_the_open_loop_deltas():
    paper = load_config(overlays=["config/paper.yaml"])
    op = Operator(paper)
    op.handle_twist(0.3, 0.5)
    s = op.steering(0)
    assert s.command is Command.LEFT and s.allocation is AllocationMode.LEFT
    assert (s.propulsion_distance_left, s.propulsion_distance_right) == (0.01, 0.04)    # VI.B
    with pytest.raises(Rejected):
        op.handle_twist(math.nan, 0.0)


def test_twist_text_round_trips_exactly():
    tw = TwistInput(0.1 + 0.2, -1 / 3)
    assert parse_twist_text(twist_text(tw)) == tw
    assert parse_input("twist:0.3,0.1") == TwistInput(0.3, 0.1)
    assert parse_input(" Forward ") is Command.FORWARD
    for bad in ["twist:0.3", "twist:a,b", "sideways"]:
        with pytest.raises(Rejected):
            parse_input(bad)


def test_tracking_off_without_the_switch():
    cfg = replace_flat(CFG, {"gait.steering.heading_tracking": False})
    assert not Operator(cfg).tracking
