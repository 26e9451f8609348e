"""The heading reference psi* and its tracking by the first legs' Delta_1 (ours).

The paper steers open loop: the operator picks the allocation (Fig. 9) and Delta_1 per
side (V.B, VI.B) and a human closes the loop.  Here the loop is closed inside the
decentralised design (docs/paper-notes.md, "Heading tracking"):

* the operator turns a command (a word or a Twist) into a desired speed -- a symmetric
  propulsion distance Delta -- and a turn rate r* of the desired heading
  (:func:`speed_to_delta`, :func:`twist_targets`);
* each first leg keeps psi* (:class:`HeadingTracker`): latched at its own trunk's yaw
  (the head's attitude sensing) when a new command arrives, then moved by r* every tick;
* every tick it chooses its Delta_1 from the error psi* - yaw and the sensed yaw rate
  (a filtered difference of its own attitude): a PD with the commanded rate as
  feed-forward, ``u = k_p e + k_d (r* - r) + k_ff r*``, Delta_1,left = Delta - u,
  Delta_1,right = Delta + u (u > 0 turns left: V.B's lever, the outer side pushes
  further), each kept within [min_propulsion_m, max_propulsion_m] while walking and 0
  at rest.

Sign conventions: yaw and psi* in odom, counter-clockwise (left) positive, in
(-pi, pi]; r*, r > 0 turn left.  No rclpy or pybullet here.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["TrackerGains", "HeadingTracker", "wrap", "side_deltas", "speed_to_delta",
           "delta_to_speed", "twist_targets", "TwistRejected"]


def wrap(angle: float) -> float:
    """``angle`` in (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


@dataclass(frozen=True)
class TrackerGains:
    """The tracker's law and limits (``gait.steering``)."""
    kp_m_per_rad: float            # Delta asymmetry per rad of heading error
    kd_m_s_per_rad: float          # ... per rad/s of yaw-rate error (rate damping)
    kff_m_s_per_rad: float         # ... per rad/s of commanded turn rate (anticipation)
    max_asymmetry_m: float         # |u| limit
    min_propulsion_m: float        # a walking side's Delta_1 stays >= this ...
    max_propulsion_m: float        # ... and <= this
    rate_filter_s: float           # time constant of the sensed yaw rate's low-pass
    max_error_rad: float           # the error that enters the P term is clipped to +-this
    asymmetry_slew_m_per_s: float = 0.0   # u changes at most this fast (0: at once)

    @classmethod
    def of(cls, gait) -> TrackerGains:
        s = gait.steering
        return cls(s.kp_m_per_rad, s.kd_m_s_per_rad, s.kff_m_s_per_rad, s.max_asymmetry_m,
                   s.min_propulsion_m, s.max_propulsion_m, s.rate_filter_s, s.max_error_rad,
                   s.asymmetry_slew_m_per_s)


def side_deltas(base: float, u: float, gains: TrackerGains) -> tuple[float, float]:
    """(Delta_1,left, Delta_1,right) for the speed Delta ``base`` and asymmetry ``u``
    (u > 0: turn left).  At rest (base <= 0) both are 0: no turning on the spot."""
    if base <= 0.0:
        return 0.0, 0.0
    limit = min(gains.max_asymmetry_m, base)      # neither side pushes backward
    u = min(limit, max(-limit, u))
    lo, hi = gains.min_propulsion_m, gains.max_propulsion_m
    return min(hi, max(lo, base - u)), min(hi, max(lo, base + u))


class HeadingTracker:
    """psi* and the PD on it, for one first leg; fed once per tick with its own yaw."""

    def __init__(self, gains: TrackerGains, dt: float):
        self.gains, self.dt = gains, dt
        self.reference: float | None = None     # psi* [rad] in odom
        self.sequence: int | None = None        # the operator command psi* was latched for
        self.yaw_rate = 0.0                     # sensed, filtered [rad/s]
        self.u = 0.0                            # the asymmetry in force (slewed) [m]
        self._yaw: float | None = None
        self._alpha = dt / (gains.rate_filter_s + dt) if gains.rate_filter_s > 0.0 else 1.0

    def sense(self, yaw: float) -> None:
        """The own trunk's yaw of this tick: updates the filtered yaw rate."""
        if self._yaw is not None:
            raw = wrap(yaw - self._yaw) / self.dt
            self.yaw_rate += self._alpha * (raw - self.yaw_rate)
        self._yaw = yaw

    def command(self, sequence: int, yaw: float, turn_rate: float) -> None:
        """A new command (``sequence`` changed) latches psi* at ``yaw``; then psi* moves
        by ``turn_rate`` [rad/s] each tick."""
        if sequence != self.sequence or self.reference is None:
            self.sequence, self.reference = sequence, wrap(yaw)
        else:
            self.reference = wrap(self.reference + turn_rate * self.dt)

    def error(self, yaw: float) -> float:
        """psi* - yaw in (-pi, pi] (> 0: the reference lies to the left); 0 before psi*."""
        return 0.0 if self.reference is None else wrap(self.reference - yaw)

    def asymmetry(self, yaw: float, turn_rate: float) -> float:
        """u [m] of the PD with feed-forward (> 0: turn left), within +-max_asymmetry_m."""
        g = self.gains
        e = min(g.max_error_rad, max(-g.max_error_rad, self.error(yaw)))
        u = g.kp_m_per_rad * e + g.kd_m_s_per_rad * (turn_rate - self.yaw_rate) + g.kff_m_s_per_rad * turn_rate
        return min(g.max_asymmetry_m, max(-g.max_asymmetry_m, u))

    def step(self, sequence: int, yaw: float, base: float, turn_rate: float) -> tuple[float, float]:
        """One tick: sense, advance psi*, and (Delta_1,left, Delta_1,right)."""
        self.sense(yaw)
        self.command(sequence, yaw, turn_rate)
        u = self.asymmetry(yaw, turn_rate)
        step = self.gains.asymmetry_slew_m_per_s * self.dt
        if step > 0.0 and abs(u - self.u) > step:
            u = self.u + math.copysign(step, u - self.u)
        self.u = u
        return side_deltas(base, u, self.gains)


# ----------------------------------------------------------------------------- speed map

def _check_table(speeds: Sequence[float], deltas: Sequence[float]) -> None:
    if len(speeds) != len(deltas) or len(speeds) < 2:
        raise ValueError("the speed table needs >= 2 (speed, Delta) pairs of equal length")
    if any(b <= a for a, b in zip(speeds, speeds[1:])) or any(b <= a for a, b in zip(deltas, deltas[1:])):
        raise ValueError("the speed table must increase strictly in speed and in Delta")


def speed_to_delta(speed: float, speeds: Sequence[float], deltas: Sequence[float]) -> float:
    """The Delta [m] that walks at ``speed`` [m/s]: the measured table interpolated
    linearly, ``speed`` clamped to the table's range (0 or less: 0, at rest)."""
    _check_table(speeds, deltas)
    if speed <= 0.0:
        return 0.0
    if speed <= speeds[0]:
        return float(deltas[0])
    for (s0, d0), (s1, d1) in zip(zip(speeds, deltas), zip(speeds[1:], deltas[1:])):
        if speed <= s1:
            return float(d0 + (d1 - d0) * (speed - s0) / (s1 - s0))
    return float(deltas[-1])


def delta_to_speed(delta: float, speeds: Sequence[float], deltas: Sequence[float]) -> float:
    """The inverse of :func:`speed_to_delta` within the table (0 at rest)."""
    _check_table(speeds, deltas)
    if delta <= 0.0:
        return 0.0
    return speed_to_delta(delta, deltas, speeds)


class TwistRejected(ValueError):
    """A Twist that is refused (non-finite or absurd); the last command stays."""


def twist_targets(linear_x: float, angular_z: float, *, deadband: float, max_linear: float,
                  max_angular: float, reject_linear: float, reject_angular: float,
                  min_speed: float, turn_speed: float) -> tuple[float, float]:
    """(speed [m/s], turn rate [rad/s]) of a Twist, teleop_twist_keyboard's convention:
    linear.x forward, angular.z > 0 left.

    Non-finite values and |linear.x| > reject_linear or |angular.z| > reject_angular are
    refused (:class:`TwistRejected`).  Within the dead band a value counts as 0; 0/0 is
    rest.  The gait walks only forward: linear.x below the dead band (also < 0) is no
    forward speed; a turn without forward speed walks at ``turn_speed`` (the gait cannot
    turn on the spot).  The speed is clamped to [min_speed, max_linear], the rate to
    +-max_angular.
    """
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise TwistRejected(f"Twist with a non-finite value (linear.x={linear_x}, angular.z={angular_z})")
    if abs(linear_x) > reject_linear or abs(angular_z) > reject_angular:
        raise TwistRejected(f"Twist beyond what the gait can be asked for (linear.x={linear_x} m/s, limit "
                            f"{reject_linear}; angular.z={angular_z} rad/s, limit {reject_angular})")
    rate = 0.0 if abs(angular_z) <= deadband else min(max_angular, max(-max_angular, angular_z))
    if linear_x > deadband:
        speed = min(max_linear, max(min_speed, linear_x))
    else:
        speed = turn_speed if rate != 0.0 else 0.0
    return speed, rate
