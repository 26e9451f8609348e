"""New contact point of the first legs and stroke speed (section V, Figs. 9 and 10).

Reading of Fig. 9 (docs/paper-notes.md, "Allocation"): every new contact point P_new_1
lies X_fr ahead of the leg origin (0.2 m ahead of the front edge of A_1, so it enters
A_1 as the robot advances).  Walking straight it lies on the target line y = Y_tgt;
turning, the leg on the inner side of the turn places it at y = Y_in and the leg on the
outer side at y = Y_out, both nearer the trunk than Y_tgt.  The outer leg's point then
lies on the turning side of its control area, and the stance of eq. (5) draws both legs'
tips back to the target line, pulling the head sideways, ahead of its centre, towards
the turn.

Fig. 10: the depth of P_new_1 is the terrain under the candidate point as the leg's own
height probe measures it (LegState.probe_depths), so a new point on an obstacle lies
on its top.  The tip approaches it from H above (mode 3, see automaton.py).

Section V.B / VI.B: Delta_1 = 0.02 m both sides straight; turning left 0.04 m on the
right and 0.01 m on the left, mirrored for a right turn.  ``stop`` sets Delta_1 = 0:
the first legs hold their contact points and the stop travels tail-wards as the rear
legs inherit it.  No rclpy or pybullet here.
"""
from __future__ import annotations

import math

import numpy as np

from fcp_gait_ros.frames import Side, backward_sign
from fcp_gait_ros.messages import AllocationMode, Command, SteeringCommand

__all__ = ["CANDIDATE_ORDER", "candidate_points", "new_first_contact_point",
           "steering_for", "COMMAND_WORDS", "parse_command"]

#: Order of LegState.probe_depths: the candidate of each allocation mode.
CANDIDATE_ORDER = (AllocationMode.FORWARD, AllocationMode.LEFT, AllocationMode.RIGHT)

#: Teleop words (std_msgs/String on /fcp/teleop) and the commands they mean.
COMMAND_WORDS = {"forward": Command.FORWARD, "left": Command.LEFT,
                 "right": Command.RIGHT, "stop": Command.STOP}


def parse_command(word: str) -> Command:
    """The command a teleop word means; ValueError naming the known words otherwise."""
    key = word.strip().lower()
    if key not in COMMAND_WORDS:
        raise ValueError(f"unknown teleop command {word!r}; expected one of: {', '.join(COMMAND_WORDS)}")
    return COMMAND_WORDS[key]


def _lateral(gait, side: Side, mode: AllocationMode) -> float:
    alloc = gait.allocation
    if mode is AllocationMode.FORWARD:
        return gait.target_y_m
    inner = (mode is AllocationMode.LEFT) == (side is Side.LEFT)
    return alloc.inner_y_m if inner else alloc.outer_y_m


def candidate_points(gait, side: Side) -> list[tuple[float, float]]:
    """(x, y) in C_1^s of the candidate point of each mode, in CANDIDATE_ORDER.

    The simulator's height probe of a first leg measures the terrain under these points.
    """
    x_ahead = -backward_sign(side) * gait.allocation.front_x_m
    return [(x_ahead, _lateral(gait, side, mode)) for mode in CANDIDATE_ORDER]


def new_first_contact_point(gait, side: Side, mode: AllocationMode, probe_depths) -> np.ndarray:
    """P_new_1 in C_1^s for an allocation mode (Fig. 9) on the sensed terrain (Fig. 10).

    Without a valid probe reading the point lies at the nominal ground depth L_z/2.
    """
    x, y = candidate_points(gait, side)[CANDIDATE_ORDER.index(mode)]
    depth = float(probe_depths[CANDIDATE_ORDER.index(mode)]) if probe_depths is not None else math.nan
    if not math.isfinite(depth):
        depth = gait.control_area.lz_m / 2.0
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
