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
  trunk pose (float64 bytes) of every tick, so two runs can be compared exactly;
* steering, per command phase: the desired heading psi* (the first legs' reference,
  reproduced here from the schedule and the head's yaw exactly as
  :class:`~fcp_gait_ros.core.steering.HeadingTracker` keeps it: latched at the head's yaw
  when the command changes, then moved at the commanded rate), the heading error
  against it (RMS, max, max after SETTLE_WINDOW_S, at the end), the achieved turn rate,
  the overshoot beyond psi* and the settling time, the body's speed (the path of the
  trunks' mean position; the head's own path, ``head_speed_mps``, also counts its
  sideways sway: at 0.1 m/s about 1.6 times the body's), and for ``stop``
  phases how far any trunk travelled and turned and when every trunk came to rest.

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
from fcp_gait_ros.core.steering import wrap

__all__ = ["Phase", "RunMetrics", "percentiles", "SETTLE_BAND_DEG", "SETTLE_WINDOW_S", "REST_SPEED_MPS"]

SWING_MODES = (1, 2, 3)
#: a phase has settled once |heading - psi*| stays within this [deg]
SETTLE_BAND_DEG = 5.0
#: heading_error_late_max_deg is the largest error this long after the phase start [s]
SETTLE_WINDOW_S = 5.0
#: a trunk is at rest below this speed (stop phases) [m/s], measured over REST_WINDOW_S
REST_SPEED_MPS = 0.02
REST_WINDOW_S = 0.5
#: a phase's speeds are path lengths sampled this often, per second [s]
SPEED_SAMPLE_S = 0.5


def _r(value: float | None, digits: int = 4) -> float | None:
    return None if value is None else round(float(value), digits)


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
    # steering (see the module docstring)
    reference_start: float = 0.0             # psi* (unwrapped) at the start [rad]
    reference_change_rad: float = 0.0
    errors: list | None = None               # heading - psi* per tick [rad]
    path_m: float = 0.0                      # path of the trunks' mean (x, y), sampled every SPEED_SAMPLE_S
    last_sample: np.ndarray | None = None
    head_path_m: float = 0.0                 # the head trunk's path, sampled alike
    head_last_sample: np.ndarray | None = None
    start_trunks: np.ndarray | None = None   # stop phases: (N, 3) x, y, yaw at the start
    max_travel_m: float = 0.0
    max_turn_rad: float = 0.0
    last_moving_s: float | None = None       # stop phases: last time a trunk moved faster than REST_SPEED_MPS
    recent: list | None = None               # stop phases: trunk (x, y) of the last REST_WINDOW_S
    ticks: int = 0
    speed_command: float = 0.0               # the operator's speed in the phase [m/s]
    turn_rate: float = 0.0                   # ... and its turn rate r* [rad/s]

    def duration_s(self, dt: float) -> float:
        return self.ticks * dt

    def steering_dict(self, dt: float) -> dict:
        e = np.degrees(np.asarray(self.errors or [0.0]))
        duration = self.duration_s(dt)
        late = e[min(int(round(SETTLE_WINDOW_S / dt)), len(e) - 1):]
        out = {"heading_ref_change_deg": round(math.degrees(self.reference_change_rad), 3),
               "heading_error_rms_deg": _r(np.sqrt(np.mean(e ** 2)), 3),
               "heading_error_max_deg": _r(np.max(np.abs(e)), 3),
               "heading_error_late_max_deg": _r(np.max(np.abs(late)), 3) if late.size else None,
               "heading_error_end_deg": _r(e[-1], 3),
               "turn_rate_deg_s": _r(math.degrees(self.heading_change_rad) / duration, 4) if duration > 0 else None,
               "speed_mps": _r(self.path_m / duration, 4) if duration > 0 else None,
               "head_speed_mps": _r(self.head_path_m / duration, 4) if duration > 0 else None,
               "speed_command_mps": _r(self.speed_command, 4)}
        ref = self.reference_change_rad
        out["turn_ratio"] = _r(self.heading_change_rad / ref, 4) if abs(ref) > 1e-9 else None
        out["speed_ratio"] = (_r(out["speed_mps"] / self.speed_command, 4)
                              if self.speed_command > 0 and out["speed_mps"] is not None else None)
        # overshoot: how far the heading went past psi* in the direction it turns -- the
        # commanded rate's, or (r* = 0: psi* latched at the heading) the way the error
        # first grows -- and when |error| last left the settling band
        if self.turn_rate != 0.0:
            sign = math.copysign(1.0, self.turn_rate)
        else:
            first = np.nonzero(np.abs(e) > 1e-9)[0]
            sign = 1.0 if first.size == 0 else math.copysign(1.0, float(e[first[0]]))
        out["overshoot_deg"] = _r(max(0.0, float(np.max(sign * e))), 3)
        outside = np.nonzero(np.abs(e) > SETTLE_BAND_DEG)[0]
        out["settling_time_s"] = (0.0 if outside.size == 0 else
                                  None if outside[-1] == len(e) - 1 else _r((outside[-1] + 1) * dt, 3))
        if self.start_trunks is not None:
            out["stop_travel_m"] = _r(self.max_travel_m)
            out["stop_turn_deg"] = _r(math.degrees(self.max_turn_rad), 3)
            out["stop_rest_after_s"] = _r(0.0 if self.last_moving_s is None else self.last_moving_s - self.t0_s, 3)
        return out

    def as_dict(self, dt: float | None = None) -> dict:
        out = {"command": self.command, "t0_s": round(self.t0_s, 6),
               "t1_s": None if self.t1_s is None else round(self.t1_s, 6),
               "forward_m": round(self.forward_m, 4),
               "heading_change_deg": round(math.degrees(self.heading_change_rad), 3)}
        if dt is not None and self.errors:
            out.update(self.steering_dict(dt))
        return out


def percentiles(values: Sequence[float]) -> dict:
    if len(values) == 0:
        return {"median": None, "p95": None, "max": None, "count": 0}
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "count": int(a.size)}


class RunMetrics:
    """Accumulates per-tick observations of a run of N segments."""

    def __init__(self, segments: int, control_dt: float, relay_radius: float,
                 deadlock_ticks: int, phases: Sequence[tuple[float, str]] = (),
                 reference: Sequence[tuple[float, bool, float, float]] = ()):
        """``phases``: (start time, label) of the schedule; ``reference``: (time, psi*
        latched, turn rate [rad/s], speed [m/s]) of each schedule entry as the operator
        took it (a change of command latches psi* at the head's yaw)."""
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
        self.reference_plan = sorted(reference, key=lambda r: r[0])
        self.reference: float | None = None      # psi*, unwrapped [rad]
        self.turn_rate = 0.0
        self.speed_command = 0.0
        self.heading_history: list[float] = []   # unwrapped head yaw per tick [rad]
        self.reference_history: list[float] = []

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
        self._reference(tick)
        self._phases(tick, head, poses)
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

    def _reference(self, tick: int) -> None:
        """psi* of this tick, as the first legs' HeadingTracker has it (unwrapped here)."""
        t = tick * self.dt
        latch = self.reference is None
        while self.reference_plan and self.reference_plan[0][0] <= t + 1e-9:
            _, changed, rate, speed = self.reference_plan.pop(0)
            latch = latch or changed
            self.turn_rate, self.speed_command = rate, speed
        if latch:
            self.reference = self.heading_unwrapped
        else:
            # the tracker keeps psi* wrapped: the same step, unwrapped
            wrapped = wrap(self.reference)
            self.reference += wrap(wrap(wrapped + self.turn_rate * self.dt) - wrapped)
        self.heading_history.append(self.heading_unwrapped)
        self.reference_history.append(self.reference)

    def _phases(self, tick: int, head: np.ndarray, poses: np.ndarray) -> None:
        t = tick * self.dt
        while self.phase_plan and self.phase_plan[0][0] <= t + 1e-9:
            t0, command = self.phase_plan.pop(0)
            self._close_phase(t)
            phase = Phase(command, t0, start_pose=head.copy(), start_heading=self.heading_unwrapped,
                          reference_start=self.reference, errors=[], last_sample=self._centroid(poses),
                          head_last_sample=head[:2].copy(),
                          speed_command=self.speed_command, turn_rate=self.turn_rate)
            if command == "stop":
                phase.start_trunks = self._trunk_xy_yaw(poses)
                phase.recent = []
            self.phases.append(phase)
        if self.phases:
            self._update_phase(self.phases[-1], head, poses, t)

    @staticmethod
    def _centroid(poses: np.ndarray) -> np.ndarray:
        """The trunks' mean (x, y) [m]: where the body is, without the head's sway."""
        return poses[:, :2].mean(axis=0)

    @staticmethod
    def _trunk_xy_yaw(poses: np.ndarray) -> np.ndarray:
        return np.array([[p[0], p[1], yaw_of(p[3:7])] for p in poses])

    def _update_phase(self, phase: Phase, head: np.ndarray, poses: np.ndarray, t: float) -> None:
        phase.heading_change_rad = self.heading_unwrapped - phase.start_heading
        h0 = yaw_of(phase.start_pose[3:7])
        d = head[:2] - phase.start_pose[:2]
        phase.forward_m = float(d[0] * math.cos(h0) + d[1] * math.sin(h0))
        phase.reference_change_rad = self.reference - phase.reference_start
        phase.errors.append(self.heading_unwrapped - self.reference)
        phase.ticks += 1
        if phase.ticks % max(1, int(round(SPEED_SAMPLE_S / self.dt))) == 0:
            centroid = self._centroid(poses)
            phase.path_m += float(norm(centroid - phase.last_sample))
            phase.last_sample = centroid
            phase.head_path_m += float(norm(head[:2] - phase.head_last_sample))
            phase.head_last_sample = head[:2].copy()
        if phase.start_trunks is not None:
            now = self._trunk_xy_yaw(poses)
            moved = now - phase.start_trunks
            phase.max_travel_m = max(phase.max_travel_m, float(np.max(np.hypot(moved[:, 0], moved[:, 1]))))
            turned = np.array([abs(wrap_angle(a)) for a in moved[:, 2]])
            phase.max_turn_rad = max(phase.max_turn_rad, float(turned.max()))
            window = max(1, int(round(REST_WINDOW_S / self.dt)))
            phase.recent.append(now[:, :2])
            if len(phase.recent) > window:
                old = phase.recent.pop(0)
                speed = np.hypot(*(now[:, :2] - old).T) / (window * self.dt)
                if float(speed.max()) >= REST_SPEED_MPS:
                    phase.last_moving_s = t
            elif phase.last_moving_s is None and len(phase.recent) == 1:
                phase.last_moving_s = t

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
            "phases": [p.as_dict(self.dt) for p in self.phases],
            "trajectory_sha256": self.hash.hexdigest(),
        }
