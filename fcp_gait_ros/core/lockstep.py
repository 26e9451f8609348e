"""The tick semantics every layout shares, and the ROS-free ``direct`` loop.

Tick k: the plant publishes the 2N leg states of tick k; every leg answers with its
command of tick k, computed from its own state of tick k and its neighbours' messages of
tick k-1 only; then the plant advances one control period.  Tick 0 reads the messages of
"tick -1", the initial state of section VI.A (controller.initial_outputs).  The first
legs also read the operator's steering *for* tick k: the operator depends on nothing
but the clock and the teleop input, so there is no cycle; a command scheduled at tick k
holds from tick k.

:class:`DirectLoop` runs that with plain objects in one process; the ROS layouts run it
over topics (fcp_gait_ros/ros) and must give bit-identical trajectories.
No rclpy or pybullet here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Protocol, Sequence

from fcp_gait_ros.core.automaton import NeighbourInputs
from fcp_gait_ros.core.controller import LegController, LegOutputs, initial_outputs
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import Command, LegCommand, LegState, SteeringCommand
from fcp_gait_ros.core.operator_logic import Operator

__all__ = ["leg_ids", "leg_index", "neighbour_inputs", "Plant", "TickObserver",
           "schedule_ticks", "DirectLoop"]


def leg_ids(segments: int) -> list[tuple[int, Side]]:
    """Leg order used everywhere: [(1, L), (1, R), (2, L), (2, R), ..., (N, R)]."""
    return [(i, side) for i in range(1, segments + 1) for side in (Side.LEFT, Side.RIGHT)]


def leg_index(segment: int, side: Side) -> int:
    return 2 * (segment - 1) + side.index


def neighbour_inputs(previous: Sequence[LegOutputs], segment: int, side: Side, segments: int,
                     steering: Optional[SteeringCommand]) -> NeighbourInputs:
    """The inputs of leg (segment, side) at tick k from all legs' outputs of tick k-1
    (and, for the first legs, the operator's steering for tick k).

    Only the fore leg, the rear leg and the coupled leg of the same segment are read.
    """
    fore = previous[leg_index(segment - 1, side)].fore_position if segment > 1 else None
    rear = previous[leg_index(segment + 1, side)].contact if segment < segments else None
    partner = previous[leg_index(segment, side.other)].in_mode_4
    return NeighbourInputs(fore=fore, rear=rear, partner=partner,
                           steering=steering if segment == 1 else None)


class Plant(Protocol):
    """What the loop needs of a body: the kinematic harness or the PyBullet simulation."""

    def leg_states(self, tick: int) -> list[LegState]: ...
    def apply_commands(self, commands: Sequence[LegCommand]) -> None: ...
    def step_tick(self) -> None: ...


TickObserver = Callable[[int, Sequence[LegState], Sequence[LegCommand]], None]


def schedule_ticks(commands: Iterable[tuple[float, Command]], control_dt: float) -> list[tuple[int, Command]]:
    """(time [s], command) pairs to (tick, command), in order."""
    return [(int(round(t / control_dt)), c) for t, c in commands]


@dataclass
class DirectLoop:
    """All 2N controllers and the operator called directly, with the lockstep semantics."""
    cfg: object
    plant: Plant
    schedule: list[tuple[int, Command]]
    observers: list[TickObserver]

    def __post_init__(self):
        n = self.cfg.robot.segments
        self.controllers = [LegController(self.cfg, i, s) for i, s in leg_ids(n)]
        self.previous = [initial_outputs(self.cfg, i, s) for i, s in leg_ids(n)]
        self.operator = Operator(self.cfg)
        self._pending = list(self.schedule)
        self.tick = 0

    def _apply_schedule(self, tick: int) -> None:
        while self._pending and self._pending[0][0] <= tick:
            self.operator.set_command(self._pending.pop(0)[1])

    def step(self) -> list[LegCommand]:
        """Run tick k; returns the commands of tick k."""
        k, n = self.tick, self.cfg.robot.segments
        self._apply_schedule(k)
        steering = self.operator.steering(k)
        states = self.plant.leg_states(k)
        commands, outputs = [], []
        for controller, state in zip(self.controllers, states):
            inputs = neighbour_inputs(self.previous, controller.segment, controller.side, n,
                                      steering)
            command, out = controller.step(state, inputs)
            commands.append(command)
            outputs.append(out)
        for observe in self.observers:
            observe(k, states, commands)
        self.plant.apply_commands(commands)
        self.plant.step_tick()
        self.previous = outputs
        self.tick = k + 1
        return commands

    def run(self, ticks: int, progress: Optional[Callable[[int], None]] = None) -> None:
        for _ in range(ticks):
            self.step()
            if progress is not None:
                progress(self.tick)
