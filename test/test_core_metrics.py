"""Per-phase steering metrics of the run summary (core/metrics.py), on made-up trajectories."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fcp_gait_ros.core.metrics import RunMetrics

DT, N = 0.01, 3


def _poses(x, y, yaw):
    q = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    return np.array([[x - 0.35 * i, y, 0.2, *q] for i in range(N)])


def _run(phases, reference, path):
    m = RunMetrics(N, DT, 0.035, 10_000, phases=phases, reference=reference)
    for k, (x, y, yaw) in enumerate(path):
        m.on_tick(k, [4] * (2 * N), _poses(x, y, yaw), np.zeros((2 * N, 3)))
    return m, m.summary()["phases"]


def test_a_turn_is_measured_against_psi_star_moving_at_the_commanded_rate():
    rate = 0.1                                              # rad/s for 4 s, the head at 80 % of it
    path = [(0.003 * k, 0.0, 0.0) for k in range(100)] + [(0.3 + 0.003 * k, 0.0, 0.8 * rate * k * DT)
                                                           for k in range(400)]
    m, (fwd, left) = _run([(0.0, "forward"), (1.0, "left")], [(0.0, False, 0.0, 0.3), (1.0, True, rate, 0.3)], path)
    assert left["heading_ref_change_deg"] == pytest.approx(math.degrees(rate * 3.99), abs=0.05)
    assert left["turn_ratio"] == pytest.approx(0.8, abs=0.01)
    assert left["heading_error_end_deg"] == pytest.approx(-math.degrees(0.2 * rate * 3.99), abs=0.05)
    assert left["speed_mps"] == pytest.approx(0.3, rel=0.02) and left["speed_ratio"] == pytest.approx(1.0, rel=0.02)
    assert fwd["turn_ratio"] is None and fwd["heading_error_max_deg"] == 0.0 and fwd["settling_time_s"] == 0.0
    assert len(m.reference_history) == len(m.heading_history) == 500


def test_forward_latches_psi_star_at_the_heading_and_overshoot_and_settling_are_measured():
    # forward from a head at 0.2 rad still turning left: it swings 0.1 rad past, then back
    swing = [0.2 + 0.1 * math.sin(math.pi * k / 200) if k < 200 else 0.2 for k in range(600)]
    path = [(0.003 * k, 0.0, h) for k, h in enumerate(swing)]
    _, (fwd,) = _run([(0.0, "forward")], [(0.0, True, 0.0, 0.3)], path)
    assert fwd["heading_ref_change_deg"] == 0.0
    assert fwd["overshoot_deg"] == pytest.approx(math.degrees(0.1), abs=0.01)
    # |error| > 5 deg while sin(pi t / 2) > 5 deg / 0.1 rad: it last leaves the band at t = 2 - t_in
    assert fwd["settling_time_s"] == pytest.approx(2.0 - 2 * math.asin(math.radians(5) / 0.1) / math.pi, abs=0.02)
    assert fwd["heading_error_late_max_deg"] == pytest.approx(0.0, abs=1e-9)


def test_stop_travel_turn_and_rest_time():
    walk = [(0.003 * k, 0.0, 0.0) for k in range(200)]
    coast = [(0.6 + 0.1 * (1 - math.exp(-k / 50.0)), 0.0, 0.02 * (1 - math.exp(-k / 50.0))) for k in range(600)]
    _, (_, stop) = _run([(0.0, "forward"), (2.0, "stop")], [(0.0, False, 0.0, 0.3), (2.0, True, 0.0, 0.0)],
                        walk + coast)
    assert stop["stop_travel_m"] == pytest.approx(0.1 * (1 - math.exp(-599 / 50.0)), abs=1e-3)
    assert stop["stop_turn_deg"] == pytest.approx(math.degrees(0.02), abs=0.01)
    # speed over the last 0.5 s below 0.02 m/s: 0.1/0.5 * (e^(-(k-50)/50) - e^(-k/50)) < 0.02
    assert 0.5 < stop["stop_rest_after_s"] < 2.0
    assert stop["speed_command_mps"] == 0.0 and stop["speed_ratio"] is None


def test_the_speed_is_the_bodys_not_the_sway_of_its_head():
    """A body walking straight at 0.1 m/s whose head sways 5 cm sideways every second: the
    phase's speed is the trunks' mean path (0.1 m/s), the head's own path is longer."""
    m = RunMetrics(N, DT, 0.035, 10_000, phases=[(0.0, "forward")], reference=[(0.0, True, 0.0, 0.1)])
    for k in range(1000):
        poses = _poses(0.001 * k, 0.0, 0.0)
        sway = 0.05 * math.sin(math.pi * (k * DT + 0.25))    # at the 0.5 s samples: +-0.035 m
        poses[0, 1] += sway
        poses[1:, 1] -= sway / (N - 1)                        # the trunks' mean stays on the line
        m.on_tick(k, [4] * (2 * N), poses, np.zeros((2 * N, 3)))
    (fwd,) = m.summary()["phases"]
    assert fwd["speed_mps"] == pytest.approx(0.1, rel=0.02) and fwd["speed_ratio"] == pytest.approx(1.0, rel=0.02)
    assert fwd["head_speed_mps"] > 1.3 * fwd["speed_mps"]
