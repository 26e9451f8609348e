"""An idealised body for verifying the automata without dynamics (issue 3, item 7).

* Stance tips (commanded mode 4, or landed) stay fixed in the world -- unless the
  other legs drag one out of its leg's reach: then it slides to the nearest reachable
  point, as a real foot slips (counted in ``slips``).
* Swing tips move in their leg frame straight toward the commanded tip position (the
  forward kinematics of the commanded angles) at ``swing_speed``; in mode 3 a tip that
  reaches its target touches the ground there.
* The trunks move as a chain on flat ground.  The push of a stance leg is the opposite
  of its desired tip displacement P_hat - P of eq. (5), in its trunk frame.  Each tick
  the head advances along its heading by ``tracking`` times the mean forward push of all
  stance legs (a leg at or past its target pulls back by at most Delta_i, as eq. (5)
  makes it; the others can drag it; the chain never backs up), slides
  sideways by the mean sideways push of the head legs, and turns by the difference of
  the mean forward pushes of all right and all left stance legs over the track width
  (the whole body resists or helps a turn, as the rear legs inherit Delta_1).  Every other trunk follows the
  path the head's centre has traced, 2L per segment behind it -- the ideal of FCP, in
  which each leg steps where the one before it stood.

The plant never reads the automata: it sees only commands, like the simulator.
No rclpy or pybullet here.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from fcp_gait_ros import kinematics, modes
from fcp_gait_ros.frames import Side, leg_axes, leg_origin
from fcp_gait_ros.lockstep import leg_ids
from fcp_gait_ros.messages import LegCommand, LegState

__all__ = ["KinematicPlant", "DEFAULT_TRACKING", "DEFAULT_SWING_SPEED"]

#: Fraction of the stance legs' desired displacement the body achieves per tick.
DEFAULT_TRACKING = 0.1
#: Speed of a swing tip relative to its trunk [m/s].
DEFAULT_SWING_SPEED = 1.0
#: A swing tip within this distance of its mode-3 target has landed [m].
LANDING_TOLERANCE_M = 1e-3


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])


class KinematicPlant:
    """Planar chain of N trunks with 2N ideal legs (see module docstring)."""

    def __init__(self, cfg, tracking: float = DEFAULT_TRACKING,
                 swing_speed: float = DEFAULT_SWING_SPEED):
        self.cfg = cfg
        self.n = cfg.robot.segments
        self.tracking = tracking
        self.swing_step = swing_speed * cfg.sim.control_dt_s
        self.geometry = kinematics.LegGeometry.from_robot(cfg.robot)
        self.w, self.l = cfg.robot.half_width_m, cfg.robot.joint_offset_m
        self.height = cfg.gait.control_area.lz_m / 2.0          # leg origin above tip centres
        self.track = 2.0 * (self.w + cfg.gait.target_y_m)
        self.ids = leg_ids(self.n)
        self.pose = np.array([[-2.0 * self.l * (i - 1), 0.0, 0.0] for i in range(1, self.n + 1)])
        tail = -2.0 * self.l * self.n - 1.0                       # the path the body stands on
        self.path = [np.array([tail, 0.0]), np.array([0.0, 0.0])]
        self.arc = [0.0, -tail]
        tip0 = modes.initial_tip(cfg.gait)
        self.tip_leg = [tip0.copy() for _ in self.ids]            # swing tips, leg frame
        self.stance = [True for _ in self.ids]
        self.tip_world = [self._leg_to_world(j, tip0) for j in range(len(self.ids))]
        self.commands: list[LegCommand] | None = None
        self.slips, self.slip_m = 0, 0.0                          # ticks x legs slipping, distance

    # ------------------------------------------------------------------ frames
    def _trunk_rotation(self, i: int) -> np.ndarray:
        c, s = math.cos(self.pose[i, 2]), math.sin(self.pose[i, 2])
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def _trunk_position(self, i: int) -> np.ndarray:
        return np.array([self.pose[i, 0], self.pose[i, 1], self.height])

    def _leg_to_world(self, j: int, p: np.ndarray) -> np.ndarray:
        segment, side = self.ids[j]
        i = segment - 1
        p_trunk = leg_axes(side) @ p + leg_origin(side, self.w)
        return self._trunk_rotation(i) @ p_trunk + self._trunk_position(i)

    def _world_to_leg(self, j: int, p: np.ndarray) -> np.ndarray:
        segment, side = self.ids[j]
        i = segment - 1
        p_trunk = self._trunk_rotation(i).T @ (p - self._trunk_position(i))
        return leg_axes(side).T @ (p_trunk - leg_origin(side, self.w))

    def tip_in_leg(self, j: int) -> np.ndarray:
        return self._world_to_leg(j, self.tip_world[j]) if self.stance[j] else self.tip_leg[j]

    # ------------------------------------------------------------------ plant API
    def leg_states(self, tick: int) -> list[LegState]:
        states = []
        for j, (segment, side) in enumerate(self.ids):
            i = segment - 1
            tip = self.tip_in_leg(j)
            ik = kinematics.inverse(self.geometry, tip, side)
            yaw = float(self.pose[i, 2] - self.pose[i - 1, 2]) if segment > 1 else 0.0
            states.append(LegState(
                tick=tick, segment=segment, side=side,
                joint_angles=np.array(ik.angles), joint_velocities=np.zeros(3),
                tip_position=tip, contact=self.stance[j],
                normal_force=0.0, intersegment_yaw=yaw, intersegment_pitch=0.0,
                trunk_position=self._trunk_position(i),
                trunk_orientation=_yaw_quat(float(self.pose[i, 2])),
                probe_depths=np.full(3, self.height) if segment == 1 else np.full(3, np.nan)))
        return states

    def apply_commands(self, commands: Sequence[LegCommand]) -> None:
        self.commands = list(commands)

    def step_tick(self) -> None:
        targets = [kinematics.forward(self.geometry, c.desired_joint_angles, c.side)
                   for c in self.commands]
        self._move_body(targets)
        self._slip()
        for j, command in enumerate(self.commands):
            if command.mode == 4:
                if not self.stance[j]:            # commanded stance in the air: drop onto the ground
                    self._land(j, self.tip_leg[j])
                continue
            if self.stance[j]:                     # lift off
                self.tip_leg[j] = self._world_to_leg(j, self.tip_world[j])
                self.stance[j] = False
            self._swing(j, targets[j], landing=command.mode == 3)

    def _slip(self) -> None:
        """A stance tip dragged out of the leg's reach slides to the nearest reachable point."""
        for j, (segment, side) in enumerate(self.ids):
            if not self.stance[j]:
                continue
            ik = kinematics.inverse(self.geometry, self.tip_in_leg(j), side)
            if ik.clamped:
                held = self._leg_to_world(j, kinematics.forward(self.geometry, ik.angles, side))
                held[2] = 0.0
                self.slip_m += float(np.linalg.norm(held - self.tip_world[j]))
                self.slips += 1
                self.tip_world[j] = held

    def _swing(self, j: int, target: np.ndarray, landing: bool) -> None:
        d = target - self.tip_leg[j]
        dist = float(np.linalg.norm(d))
        self.tip_leg[j] = target.copy() if dist <= self.swing_step else self.tip_leg[j] + d * (self.swing_step / dist)
        if landing and dist <= self.swing_step + LANDING_TOLERANCE_M:
            self._land(j, self.tip_leg[j])

    def _land(self, j: int, tip_leg: np.ndarray) -> None:
        world = self._leg_to_world(j, tip_leg)
        world[2] = 0.0                             # flat ground at the tip-centre plane
        self.tip_world[j] = world
        self.stance[j] = True

    def _move_body(self, targets: list[np.ndarray]) -> None:
        forward = {Side.LEFT: [], Side.RIGHT: []}
        head_lateral = []
        for j, (segment, side) in enumerate(self.ids):
            if not (self.stance[j] and self.commands[j].mode == 4):
                continue
            push = -(leg_axes(side) @ (targets[j] - self.tip_in_leg(j)))   # trunk frame
            forward[side].append(push[0])
            if segment == 1:
                head_lateral.append(push[1])
        pushes = forward[Side.LEFT] + forward[Side.RIGHT]
        if not pushes:
            return
        # The chain only advances (a chain driven backward along its path jackknifes).
        ds = max(0.0, self.tracking * float(np.mean(pushes)))
        lateral = self.tracking * float(np.mean(head_lateral)) if head_lateral else 0.0
        dtheta = 0.0
        if forward[Side.LEFT] and forward[Side.RIGHT]:
            dtheta = self.tracking * float(np.mean(forward[Side.RIGHT]) - np.mean(forward[Side.LEFT])) / self.track
        pose = self.pose[0]
        pose[2] += dtheta
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose[0] += ds * c - lateral * s
        pose[1] += ds * s + lateral * c
        self._follow_path()

    def _follow_path(self) -> None:
        """Every other trunk follows the path the head's centre has traced (FCP's ideal)."""
        head = self.pose[0, :2].copy()
        step = float(np.linalg.norm(head - self.path[-1]))
        if step > 1e-12:
            self.path.append(head)
            self.arc.append(self.arc[-1] + step)
        arc = np.asarray(self.arc)
        pts = np.asarray(self.path)
        s_head = arc[-1]

        def at(s: float) -> np.ndarray:
            return np.array([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])])

        for i in range(1, self.n):
            centre_s = s_head - 2.0 * self.l * i
            front, rear = at(centre_s + self.l), at(centre_s - self.l)
            self.pose[i, :2] = at(centre_s)
            d = front - rear
            if float(d @ d) > 1e-18:
                self.pose[i, 2] = math.atan2(d[1], d[0])
        # Keep only the part of the path the tail still needs.
        keep = int(np.searchsorted(arc, s_head - 2.0 * self.l * self.n - 1.0)) - 1
        if keep > 0:
            del self.path[:keep], self.arc[:keep]

    # ------------------------------------------------------------------ observation
    def trunk_poses(self) -> np.ndarray:
        out = np.zeros((self.n, 7))
        for i in range(self.n):
            out[i, :3] = self._trunk_position(i)
            out[i, 3:] = _yaw_quat(float(self.pose[i, 2]))
        return out

    def tip_world_positions(self) -> np.ndarray:
        return np.array([self.tip_world[j] if self.stance[j] else self._leg_to_world(j, self.tip_leg[j])
                         for j in range(len(self.ids))])
