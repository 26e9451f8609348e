"""What a subscriber accepts: the checks of every lockstep message, and the counter of
what was refused.

Each ``check_*`` returns None for a message that may be used, or a short reason
(``"non-finite joint angle"``) for one that must not; the nodes refuse such a message,
count it by reason (:class:`Rejections`: one warning per reason and second, the rest
counted) and never use it.  A message from inside a healthy graph never fails a check,
so a run without bad input computes exactly what it did without them.  What the checks
cannot tell apart is a well-formed message of the right tick from a forger that arrives
first; the default's loopback-only transport (docs/graph.md, "Failure model") keeps such a
forger on this host.  Pure module: no rclpy, no pybullet.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.messages import Command, Contact, ForeLegPosition, InMode4, LegCommand, LegState, SteeringCommand

__all__ = ["check_leg_command", "check_carried_position", "check_leg_state", "check_fore_position", "check_contact",
           "check_in_mode_4", "check_steering", "check_stamp", "Rejections", "FUTURE_TICKS",
           "JOINT_LIMIT_TOLERANCE_RAD", "MAX_PROPULSION_M"]

#: A neighbour message stamped more than this many ticks after the tick a leg computes
#: next is from the future: in lockstep a neighbour is at most a tick or two ahead.
FUTURE_TICKS = 50
#: Joint targets may lie this far outside robot.joint_lower/upper_rad (rounding of the IK's clamp).
JOINT_LIMIT_TOLERANCE_RAD = 1e-6
#: Delta_i above this is not a stroke length but a broken message [m].
MAX_PROPULSION_M = 1.0


def _floats(values):
    """A numpy array as a list of Python floats (cheaper to iterate); anything else as is."""
    return values.tolist() if isinstance(values, np.ndarray) else values


def _finite(values) -> bool:
    """Every value finite.  The fast path is one ``math.fsum`` over Python floats (a numpy
    array's ``tolist()``: iterating the array itself makes a numpy scalar per value):
    finite iff every term is (NaN or an infinity makes the sum NaN or infinite;
    ``-inf + inf`` raises ValueError).  Only a sum of finite values too large for a float
    (OverflowError) or a value fsum does not take (TypeError) goes the per-value way.
    Measured in a tight loop: about 0.25 against 1.35 us for an array of 3, and a
    LegState's whole check 1.8-2.5 against 5.2-8.5 us; about 230 calls per control tick at
    N = 10 in the ROS layouts."""
    values = _floats(values)
    try:
        return math.isfinite(math.fsum(values))
    except ValueError:
        return False
    except (OverflowError, TypeError):
        return all(math.isfinite(float(v)) for v in values)


def check_stamp(tick: int, stamp_ns: int, dt_ns: int) -> str | None:
    """The header stamp must be the message's tick times the control period."""
    if stamp_ns != tick * dt_ns:
        return "stamp does not match the tick"
    return None


def _sender(msg, segment: int, side: Side) -> str | None:
    if msg.segment != segment or msg.side is not side:
        return f"from leg {msg.side.value}{msg.segment}, not {side.value}{segment}"
    return None


def check_leg_command(c: LegCommand, segment: int, side: Side, lower, upper) -> str | None:
    """The simulator's check of a LegCommand on leg (segment, side)'s topic: its leg id,
    finite targets within the joint limits (``lower``/``upper``: robot.joint_*_rad), a
    finite tip, a mode 0..4 and a damping K_d that is NaN (the configured one) or finite and
    not negative.  (The tick is the caller's: only the current one counts.)"""
    if c.segment != segment or c.side is not side:
        return "wrong leg id"
    q = _floats(c.desired_joint_angles)
    if not _finite(q) or not _finite(c.desired_tip_position):
        return "non-finite target"
    tol = JOINT_LIMIT_TOLERANCE_RAD
    for v, lo, hi in zip(q, lower, upper):
        v = float(v)
        if v < lo - tol or v > hi + tol:
            return "joint target out of range"
    if not 0 <= int(c.mode) <= 4:
        return "unknown mode"
    kd = float(c.kd)
    if not (math.isnan(kd) or (math.isfinite(kd) and kd >= 0.0)):
        return "bad motor damping"
    return None


def check_carried_position(c: LegCommand, f: ForeLegPosition, sender: tuple[int, Side], lower,
                           upper) -> str | None:
    """A rear leg's check of its fore leg's LegCommand for the position it carries
    (``sim.fore_position: in_command``): the command as the simulator checks its content
    (a broken command is broken for both its readers), then the position."""
    return check_leg_command(c, *sender, lower, upper) or check_fore_position(f, sender)


def check_leg_state(s: LegState, segment: int, side: Side) -> str | None:
    """A leg's check of its own LegState: for this leg, every value finite (the probe
    depths may be NaN: no terrain under a probe)."""
    if s.segment != segment or s.side is not side:
        return "state not for this leg"
    if not (_finite(s.joint_angles) and _finite(s.joint_velocities) and _finite(s.tip_position)
            and _finite(s.trunk_position) and _finite(s.trunk_orientation)
            and _finite((s.normal_force, s.intersegment_yaw, s.intersegment_pitch))):
        return "non-finite state"
    if any(math.isinf(float(v)) for v in _floats(s.probe_depths)):
        return "infinite probe depth"
    return None


def check_fore_position(f: ForeLegPosition, sender: tuple[int, Side]) -> str | None:
    """From the expected leg, a mode 1..4, a finite tip, a finite contact point in mode 4
    (NaN outside stance, by the protocol), a finite Delta in [0, MAX_PROPULSION_M]."""
    bad = _sender(f, *sender)
    if bad:
        return bad
    if not 1 <= int(f.mode) <= 4:
        return "unknown mode"
    if not _finite(f.tip_position):
        return "non-finite tip"
    if int(f.mode) == 4 and not _finite(f.contact_point):
        return "non-finite contact point"
    d = float(f.propulsion_distance)
    if not (math.isfinite(d) and 0.0 <= d <= MAX_PROPULSION_M):
        return "propulsion distance out of range"
    return None


def check_contact(c: Contact, sender: tuple[int, Side]) -> str | None:
    return _sender(c, *sender)


def check_in_mode_4(m: InMode4, sender: tuple[int, Side]) -> str | None:
    return _sender(m, *sender)


def check_steering(s: SteeringCommand) -> str | None:
    if not (_finite((s.propulsion_distance_left, s.propulsion_distance_right))
            and 0.0 <= s.propulsion_distance_left <= MAX_PROPULSION_M
            and 0.0 <= s.propulsion_distance_right <= MAX_PROPULSION_M):
        return "propulsion distance out of range"
    if s.command not in tuple(Command):
        return "unknown command"
    return None


class Rejections:
    """Refused messages, counted by (what, reason); ``warn(text)`` is called for the first
    refusal of each reason and then at most once per ``period_s`` with the count of the
    ones not shown.  ``now`` is the caller's clock (wall time in the nodes)."""

    def __init__(self, warn: Callable[[str], None], period_s: float = 1.0):
        self.counts: dict[str, int] = {}
        self._warn, self.period_s = warn, period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def refuse(self, what: str, reason: str, now: float, detail: str = "") -> None:
        key = f"{what}: {reason}"
        self.counts[key] = self.counts.get(key, 0) + 1
        last = self._last.get(key)
        if last is None or now - last >= self.period_s:
            extra = self._suppressed.pop(key, 0)
            more = f" ({extra} more since the last warning)" if extra else ""
            self._warn(f"refused a {what}: {reason}{(' (' + detail + ')') if detail else ''}; "
                       f"not used{more}")
            self._last[key] = now
        else:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
