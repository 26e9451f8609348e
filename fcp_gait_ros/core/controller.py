"""One leg's controller: its automaton (Fig. 7) plus inverse kinematics (eq. (1) set point).

This is everything a leg node does per tick: ``step(state, inputs)`` answers the
LegState of tick k with the LegCommand of tick k and the three neighbour messages of
tick k, from the neighbour messages of tick k-1 only.  No rclpy or pybullet here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fcp_gait_ros.core import kinematics, modes
from fcp_gait_ros.core.automaton import Mode, NeighbourInputs, make_automaton
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.mechanisms import Mechanism, mechanisms_of
from fcp_gait_ros.core.messages import Contact, ForeLegPosition, InMode4, LegCommand, LegState

__all__ = ["LegOutputs", "LegController", "initial_outputs"]


@dataclass(slots=True)
class LegOutputs:
    """The neighbour messages a leg publishes after a tick."""
    fore_position: ForeLegPosition   # -> rear leg i+1
    contact: Contact                 # -> fore leg i-1
    in_mode_4: InMode4               # -> coupled leg


def initial_outputs(cfg, segment: int, side: Side) -> LegOutputs:
    """The messages of "tick -1" every layout feeds to tick 0: the initial state of VI.A."""
    tip = modes.initial_tip(cfg.gait)
    return LegOutputs(
        ForeLegPosition(tick=-1, segment=segment, side=side, mode=int(Mode.STANCE),
                        tip_position=tip.copy(), contact_point=tip.copy(),
                        propulsion_distance=cfg.gait.propulsion.straight_m),
        Contact(tick=-1, segment=segment, side=side, contact_count=0),
        InMode4(tick=-1, segment=segment, side=side, in_mode_4=True, ready_to_leave=False))


class LegController:
    """Automaton + IK of one leg (segment i, side s)."""

    def __init__(self, cfg, segment: int, side: Side):
        self.cfg, self.segment, self.side = cfg, segment, side
        self.automaton = make_automaton(cfg, segment, side)
        self.geometry = kinematics.LegGeometry.from_robot(cfg.robot)
        g = cfg.gait
        on = mechanisms_of(g)
        self._kd_at_rest = g.kd_at_rest if Mechanism.REST_DAMPING in on else g.kd      # ours ("Stop")
        self._yaw_hold = g.steering.rest_yaw_hold_radius_m if Mechanism.REST_YAW_HOLD in on else 0.0  # ours

    @property
    def mode(self) -> Mode:
        return self.automaton.mode

    def rebuild(self, state: LegState, inputs: NeighbourInputs) -> None:
        """A restarted leg's first tick: a fresh automaton made to agree with what it
        observes (LegAutomaton.rebuild); ``step`` then answers the tick."""
        self.automaton = make_automaton(self.cfg, self.segment, self.side)
        self.automaton.rebuild(state, inputs)

    def on_rejoin(self) -> None:
        """A stopped leg's first tick after it resumes (LegAutomaton.on_rejoin)."""
        self.automaton.on_rejoin()

    def step(self, state: LegState, inputs: NeighbourInputs) -> tuple[LegCommand, LegOutputs]:
        if state.segment != self.segment or state.side is not self.side:
            raise ValueError(f"state of leg {state.side.value}{state.segment} given to "
                             f"controller of leg {self.side.value}{self.segment}")
        result = self.automaton.step(state, inputs)
        ik = kinematics.inverse(self.geometry, result.desired_tip, self.side,
                                previous_yaw=float(state.joint_angles[0]),
                                yaw_hold_radius=self._yaw_hold if result.at_rest else 0.0)
        command = LegCommand(tick=state.tick, segment=self.segment, side=self.side,
                             desired_joint_angles=np.array(ik.angles),
                             desired_tip_position=np.array(result.desired_tip, dtype=float),
                             mode=int(result.mode), ik_clamped=ik.clamped,
                             kd=self._kd_at_rest if result.at_rest else self.cfg.gait.kd)
        return command, LegOutputs(result.fore_position, result.contact, result.in_mode_4)
