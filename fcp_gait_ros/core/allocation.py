"""New contact point of the first legs and stroke speed (section V, Figs. 9 and 10).

Reading of Fig. 9 (docs/paper-notes.md, "Allocation"): walking straight, P_new_1 lies on
the target line y = Y_tgt, X_fr ahead of the leg origin (ahead of the front edge of A_1,
so it enters A_1 as the robot advances).  Turning, the pair of forward points is turned
about the head's centre toward the turn side -- so both lie on the turning side of the
control areas ("allocated on the left side of the control area") -- at most by the
angle that brings the outer leg's point to y = Y_out (turn_angle); the inner leg's point
lies at y = Y_in.  The outer point then lies further ahead than the inner one: the
outer side's steps get longer, and since every rear leg steps where its fore leg stood,
the body follows a curve.  The automaton turns the pair by the error between a
reference heading (the "desired moving direction" of V.A) and the head's own heading.

Fig. 10: the depth of P_new_1 is the terrain under the point as the leg's own height
probe measures it (LegState.probe_depths: the forward point and two points beyond it).
When the probe sees terrain higher than at the point, by more than H/2, within that
look-ahead -- "when an obstacle exists ahead of the robot" -- the point is made on the
obstacle, on the farthest higher sample.  The tip approaches it from H above (mode 3,
see automaton.py).

Section V.B / VI.B: Delta_1 = 0.02 m both sides straight; turning left 0.04 m on the
right and 0.01 m on the left, mirrored for a right turn.  ``stop`` sets Delta_1 = 0:
the first legs hold their contact points and the stop travels tail-wards as the rear
legs inherit it.  No rclpy or pybullet here.
"""
from __future__ import annotations

import math

import numpy as np

from fcp_gait_ros.core.frames import Side, backward_sign
from fcp_gait_ros.core.messages import AllocationMode, Command, SteeringCommand

__all__ = ["PROBE_SAMPLES", "probe_points", "turn_angle",
           "new_first_contact_point",
           "steering_for", "COMMAND_WORDS", "parse_command"]

#: Samples of the first legs' height probe along the forward line (LegState.probe_depths).
PROBE_SAMPLES = 3

#: Teleop words (std_msgs/String on /fcp/teleop) and the commands they mean.
COMMAND_WORDS = {"forward": Command.FORWARD, "left": Command.LEFT,
                 "right": Command.RIGHT, "stop": Command.STOP}


def parse_command(word: str) -> Command:
    """The command a teleop word means; ValueError naming the known words otherwise."""
    key = word.strip().lower()
    if key not in COMMAND_WORDS:
        raise ValueError(f"unknown teleop command {word!r}; expected one of: {', '.join(COMMAND_WORDS)}")
    return COMMAND_WORDS[key]


def turn_angle(cfg) -> float:
    """The angle [rad] that turns the forward point of the outer leg, about the trunk
    centre, onto y = Y_out (solves (W + Y_tgt) cos a - X_fr sin a = W + Y_out)."""
    gait, w = cfg.gait, cfg.robot.half_width_m
    radius = math.hypot(w + gait.target_y_m, gait.allocation.front_x_m)
    phase = math.atan2(gait.allocation.front_x_m, w + gait.target_y_m)
    ratio = (w + gait.allocation.outer_y_m) / radius
    if not -1.0 <= ratio <= 1.0:
        raise ValueError("gait.allocation.outer_y_m cannot be reached by turning the forward point")
    return max(0.0, math.acos(ratio) - phase)


def _candidate(cfg, side: Side, mode: AllocationMode, rotation: float | None = None) -> tuple[float, float]:
    """(x, y) in C_1^s of P_new_1: the forward point turned about the trunk centre by
    ``rotation`` [rad, + = left] (default: 0 forward, +-turn_angle turning)."""
    gait, w = cfg.gait, cfg.robot.half_width_m
    sigma = backward_sign(side)
    if rotation is None:
        rotation = {AllocationMode.FORWARD: 0.0, AllocationMode.LEFT: turn_angle(cfg),
                    AllocationMode.RIGHT: -turn_angle(cfg)}[mode]
    y_side = (w + gait.target_y_m) * (1.0 if side is Side.LEFT else -1.0)   # trunk y of the point
    x_trunk = gait.allocation.front_x_m * math.cos(rotation) - y_side * math.sin(rotation)
    if mode is AllocationMode.FORWARD:
        y_leg = gait.target_y_m
    else:
        inner = (mode is AllocationMode.LEFT) == (side is Side.LEFT)
        y_leg = gait.allocation.inner_y_m if inner else gait.allocation.outer_y_m
    # trunk x -> leg x: left legs x = -x_trunk, right legs x = +x_trunk (frames.leg_axes).
    return (-sigma * x_trunk, y_leg)


def probe_points(cfg, side: Side) -> list[tuple[float, float]]:
    """(x, y) in C_1^s under which a first leg's height probe measures the terrain
    (LegState.probe_depths): the forward point and PROBE_SAMPLES - 1 points beyond it,
    gait.allocation.probe_spacing_m apart on the target line -- the look-ahead that lets
    the leg see an obstacle before its trunk runs into it (Fig. 10)."""
    gait = cfg.gait
    sigma = backward_sign(side)
    return [(-sigma * (gait.allocation.front_x_m + k * gait.allocation.probe_spacing_m), gait.target_y_m)
            for k in range(PROBE_SAMPLES)]


def new_first_contact_point(cfg, side: Side, mode: AllocationMode, probe_depths,
                            rotation: float | None = None) -> np.ndarray:
    """P_new_1 in C_1^s for an allocation mode (Fig. 9) on the sensed terrain (Fig. 10),
    turned by ``rotation`` (see _candidate; fcp_gait_ros.core.automaton passes the heading error).

    Without a valid probe reading the point lies at the nominal ground depth L_z/2.
    """
    gait = cfg.gait
    x, y = _candidate(cfg, side, mode, rotation)
    depths = [float(d) for d in probe_depths] if probe_depths is not None else []
    depth = depths[0] if depths and math.isfinite(depths[0]) else gait.control_area.lz_m / 2.0
    # Fig. 10: terrain higher than at the point, by more than H/2, within the look-ahead is
    # an obstacle ahead: make the point on it, on the farthest higher sample (margin on
    # its top for the rear legs, whose points lie 2R further back each).
    higher = [k for k, d in enumerate(depths) if k > 0 and math.isfinite(d)
              and d < depth - gait.allocation.obstacle_clearance_m / 2.0]
    if higher:
        k = higher[-1]
        x += -backward_sign(side) * k * gait.allocation.probe_spacing_m
        depth = depths[k]
    return np.array([x, y, depth])


def steering_for(gait, command: Command, tick: int, sequence: int) -> SteeringCommand:
    """The steering message of section V for an operator command (Delta_1 of VI.B)."""
    prop = gait.propulsion
    if command is Command.FORWARD:
        alloc, left, right = AllocationMode.FORWARD, prop.straight_m, prop.straight_m
    elif command is Command.LEFT:
        alloc, left, right = AllocationMode.LEFT, prop.turn_slow_m, prop.turn_fast_m
    elif command is Command.RIGHT:
        alloc, left, right = AllocationMode.RIGHT, prop.turn_fast_m, prop.turn_slow_m
    else:
        alloc, left, right = AllocationMode.FORWARD, 0.0, 0.0
    return SteeringCommand(tick=tick, command=command, allocation=alloc,
                           propulsion_distance_left=left, propulsion_distance_right=right,
                           sequence=sequence)
