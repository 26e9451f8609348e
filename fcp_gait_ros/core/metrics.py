"""Run metrics: what the summary JSON and the verification harness report.

Fed once per tick with the legs' modes, the trunk poses and the world positions of the
tips (from whatever plant runs: the kinematic harness or PyBullet).  Everything is
measured in the world frame:

* relay error: at each landing (mode 3 -> 4) of a leg i > 1, the distance between its
  tip and the fore leg's contact point moved 2R backward along the fore leg's x axis --
  the FCP invariant "a leg tip lands where its fore leg's tip stood (offset by 2R)";
* coupled-swing violations: ticks in which the two legs In-Mode-4 couples (the left and
  right legs of one segment) are both in modes 1-3; pair/adjacent swing counts;
* steps per leg, deadlock (a leg stuck in one mode), heading change per command phase,
  forward / lateral displacement of the head, and ``trajectory_sha256``, a hash of every
  trunk pose (float64 bytes) of every tick, so two runs can be compared exactly.

No rclpy or pybullet here.
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.linalg import norm
from fcp_gait_ros.core.pose import quat_to_matrix, wrap_angle, yaw_of

__all__ = ["Phase", "RunMetrics", "percentiles"]

SWING_MODES = (1, 2, 3)


@dataclass
class Phase:
    """One teleop command of the schedule and what the robot did while it held."""
    command: str
    t0_s: float
    t1_s: float | None = None
    start_pose: np.ndarray | None = None
    start_heading: float = 0.0
    heading_change_rad: float = 0.0
    forward_m: float = 0.0

    def as_dict(self) -> dict:
        return {"command": self.command, "t0_s": round(self.t0_s, 6),
                "t1_s": None if self.t1_s is None else round(self.t1_s, 6),
                "forward_m": round(self.forward_m, 4),
                "heading_change_deg": round(math.degrees(self.heading_change_rad), 3)}


def percentiles(values: Sequence[float]) -> dict:
    if len(values) == 0:
        return {"median": None, "p95": None, "max": None, "count": 0}
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "count": int(a.size)}


class RunMetrics:
    """Accumulates per-tick observations of a run of N segments."""

    def __init__(self, segments: int, control_dt: float, relay_radius: float,
                 deadlock_ticks: int, phases: Sequence[tuple[float, str]] = ()):
        self.n, self.dt, self.relay_radius = segments, control_dt, relay_radius
        self.deadlock_ticks = deadlock_ticks
        self.hash = hashlib.sha256()
        self.ticks = 0
        self.prev_modes: np.ndarray | None = None
        self.steps = np.zeros(2 * segments, dtype=int)
        self.ticks_in_mode = np.zeros(2 * segments, dtype=int)
        self.longest_in_mode = np.zeros(2 * segments, dtype=int)
        self.relay_errors: list[float] = []
        self.landings: list[dict] = []          # first legs' contact points etc. (figures)
        self.coupled_swing_violations = 0
        self.pair_swing_ticks = 0
        self.adjacent_swing_ticks = 0
        self.initial_pose: np.ndarray | None = None
        self.last_pose: np.ndarray | None = None
        self.heading_unwrapped = 0.0
        self._last_heading: float | None = None
        self.phase_plan = sorted(phases)
        self.phases: list[Phase] = []
        self.mode_history: list[np.ndarray] = []
        self.head_path: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ per tick
    def on_tick(self, tick: int, modes: Sequence[int], trunk_poses: np.ndarray,
                tip_world: np.ndarray) -> None:
        """Modes after tick k's transitions, trunk poses (N x 7: xyz + quaternion xyzw) and
        tip centres in the world (2N x 3) as the plant had them at tick k."""
        modes = np.asarray(modes, dtype=int)
        poses = np.ascontiguousarray(trunk_poses, dtype=np.float64)
        self.hash.update(poses.tobytes())
        head = poses[0]
        heading = yaw_of(head[3:7])
        if self.initial_pose is None:
            self.initial_pose = head.copy()
            self._last_heading = heading
        self.heading_unwrapped += wrap_angle(heading - self._last_heading)
        self._last_heading = heading
        self.last_pose = head.copy()
        self._phases(tick, head)
        self._swing_counts(modes)
        if self.prev_modes is not None:
            landed = (self.prev_modes == 3) & (modes == 4)
            for j in np.nonzero(landed)[0]:
                self._landing(int(j), tick, poses, tip_world)
            # a leg held by the simulator (mode 0, core/faults.py HELD_MODE: out of the
            # graph) is not stuck in a mode: it has none
            changed = (modes != self.prev_modes) | (modes == 0)
            self.ticks_in_mode = np.where(changed, 0, self.ticks_in_mode + 1)
        self.longest_in_mode = np.maximum(self.longest_in_mode, self.ticks_in_mode)
        self.prev_modes = modes
        self.mode_history.append(modes.astype(np.int8))
        self.head_path.append((float(head[0]), float(head[1])))
        self.ticks += 1

    def _swing_counts(self, modes: np.ndarray) -> None:
        swing = np.isin(modes, SWING_MODES).reshape(self.n, 2)      # rows: segments; cols: L, R
        pair = int(np.count_nonzero(swing[:, 0] & swing[:, 1]))
        self.coupled_swing_violations += int(pair > 0)
        self.pair_swing_ticks += int(pair > 0)
        adjacent = np.count_nonzero(swing[1:, :] & swing[:-1, :])
        self.adjacent_swing_ticks += int(adjacent > 0)

    def _landing(self, j: int, tick: int, poses: np.ndarray, tip_world: np.ndarray) -> None:
        self.steps[j] += 1
        segment, side = j // 2 + 1, Side.from_index(j % 2)
        record = {"tick": tick, "segment": segment, "side": side.value,
                  "point": [float(v) for v in tip_world[j]]}
        if segment > 1:
            fore = j - 2
            backward = -quat_to_matrix(poses[segment - 2][3:7])[:, 0]     # -x of trunk i-1
            expected = tip_world[fore] + 2.0 * self.relay_radius * backward
            error = norm(tip_world[j] - expected)
            self.relay_errors.append(error)
            record["relay_error_m"] = error
        self.landings.append(record)

    def _phases(self, tick: int, head: np.ndarray) -> None:
        t = tick * self.dt
        while self.phase_plan and self.phase_plan[0][0] <= t + 1e-9:
            t0, command = self.phase_plan.pop(0)
            self._close_phase(t)
            self.phases.append(Phase(command, t0, start_pose=head.copy(),
                                     start_heading=self.heading_unwrapped))
        if self.phases:
            self._update_phase(self.phases[-1], head)

    def _update_phase(self, phase: Phase, head: np.ndarray) -> None:
        phase.heading_change_rad = self.heading_unwrapped - phase.start_heading
        h0 = yaw_of(phase.start_pose[3:7])
        d = head[:2] - phase.start_pose[:2]
        phase.forward_m = float(d[0] * math.cos(h0) + d[1] * math.sin(h0))

    def _close_phase(self, t: float) -> None:
        if self.phases and self.phases[-1].t1_s is None:
            self.phases[-1].t1_s = t

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict:
        """The metrics part of the run summary (the simulator's and the harness's)."""
        self._close_phase(self.ticks * self.dt)
        h0 = yaw_of(self.initial_pose[3:7]) if self.initial_pose is not None else 0.0
        d = (self.last_pose[:2] - self.initial_pose[:2]) if self.initial_pose is not None else np.zeros(2)
        forward = float(d[0] * math.cos(h0) + d[1] * math.sin(h0))
        lateral = float(-d[0] * math.sin(h0) + d[1] * math.cos(h0))
        relay = percentiles(self.relay_errors)
        return {
            "ticks": self.ticks,
            "sim_time_s": round(self.ticks * self.dt, 6),
            "forward_m": round(forward, 4),
            "lateral_m": round(lateral, 4),
            "heading_change_deg": round(math.degrees(self.heading_unwrapped), 3),
            "steps_per_leg": {"min": int(self.steps.min()), "max": int(self.steps.max())},
            "relay_error_m": relay,
            "coupled_swing_violations": self.coupled_swing_violations,
            "pair_swing_ticks": self.pair_swing_ticks,
            "adjacent_swing_ticks": self.adjacent_swing_ticks,
            "longest_in_one_mode_ticks": int(self.longest_in_mode.max()),
            "deadlock": bool(self.longest_in_mode.max() > self.deadlock_ticks),
            "phases": [p.as_dict() for p in self.phases],
            "trajectory_sha256": self.hash.hexdigest(),
        }
