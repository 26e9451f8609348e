"""The paper's set-point laws of modes 3 and 4, and our mechanisms over them.

The paper gives the laws; a 73 kg PyBullet body needs a few additions
(docs/paper-notes.md says why, with the measurements).  Each addition is a named
:class:`Mechanism` switched by one configuration key (:data:`SWITCHES`);
``config/paper.yaml`` switches every switchable one off, and :func:`mechanisms_of`
tells which are on for a configuration.

* Mode 4 (stance), :class:`StanceLaw`: eq. (5) toward P_target with P_i the measured tip
  (:func:`fcp_gait_ros.core.modes.stance_desired_point`), then, in this order, each stance
  mechanism switched on, each taking the set point so far:

  1. ``single_stance_hold`` -- while the coupled leg is not in mode 4, the tip is held (no
     lead);
  2. ``brace_at_target`` -- a tip at or behind P_target is pulled back toward it with a
     lead of up to brace_max_lead_m;
  3. ``hold_support`` -- the set point is moved along gravity so that the leg origin is
     held at a depth that approaches L_z/2 by support_rate_m per tick from where the tip
     landed; with ``load_sharing`` that depth also follows the leg's own normal force.

  With none of them, the law is eq. (5) alone (the paper).
* Mode 3 (swing phase 3), :class:`ApproachLaw`: the paper aims at P_new_i until
  touchdown; the first legs approach it from H above (Fig. 10, a reading of the paper),
  with ``approach_from_above`` legs 2..N do so from approach_height_m; and the
  ``landing_search`` lets a tip that reached P_new_i without touching ground go on down
  along gravity (it has no switch: without it such a leg hovers for ever).
* The guards' additions (``lift_when_fore_ready``, ``fore_ready_timeout``,
  ``fore_ready_latch``, ``reach_timeout``, ``midair_timeout``), the first legs' heading holds (``heading_hold``,
  ``point_heading_hold``), the heading tracking (``heading_tracking``, core/steering.py),
  the Delta relay (``delta_relay_every_tick``, ``symmetric_relay``) and
  ``rest_when_stopped`` live in the automaton (core/automaton.py), which asks
  :func:`mechanisms_of` whether they are on.

No rclpy or pybullet here.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from fcp_gait_ros.core import modes
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.core.linalg import dot, norm
from fcp_gait_ros.core.messages import InMode4, LegState

__all__ = ["Mechanism", "Switch", "SWITCHES", "mechanisms_of",
           "StanceMechanism", "SingleStanceHold", "BraceAtTarget", "HoldSupport", "LoadSharing",
           "StanceLaw", "stance_law", "ApproachLaw"]


class Mechanism(Enum):
    """Our additions to the paper, by name (docs/paper-notes.md)."""
    SINGLE_STANCE_HOLD = "single_stance_hold"
    BRACE_AT_TARGET = "brace_at_target"
    HOLD_SUPPORT = "hold_support"
    LOAD_SHARING = "load_sharing"
    APPROACH_FROM_ABOVE = "approach_from_above"
    LANDING_SEARCH = "landing_search"
    LIFT_WHEN_FORE_READY = "lift_when_fore_ready"
    FORE_READY_TIMEOUT = "fore_ready_timeout"
    FORE_READY_LATCH = "fore_ready_latch"
    REACH_TIMEOUT = "reach_timeout"
    MIDAIR_TIMEOUT = "midair_timeout"
    HEADING_HOLD = "heading_hold"
    POINT_HEADING_HOLD = "point_heading_hold"
    HEADING_TRACKING = "heading_tracking"
    DELTA_RELAY_EVERY_TICK = "delta_relay_every_tick"
    SYMMETRIC_RELAY = "symmetric_relay"
    REST_WHEN_STOPPED = "rest_when_stopped"
    REST_DAMPING = "rest_damping"
    REST_LANDING_BELOW = "rest_landing_below"
    REST_YAW_HOLD = "rest_yaw_hold"


@dataclass(frozen=True)
class Switch:
    """The configuration key of a mechanism and when it is on (``gait`` -> bool)."""
    key: str | None                    # None: always on (no switch)
    on: Callable[[object], bool]
    notes: str                            # the section of docs/paper-notes.md


SWITCHES: dict[Mechanism, Switch] = {
    Mechanism.SINGLE_STANCE_HOLD: Switch("gait.stance.propel_in_single_stance",
                                         lambda g: not g.stance.propel_in_single_stance, "Stance"),
    Mechanism.BRACE_AT_TARGET: Switch("gait.stance.brace_at_target",
                                      lambda g: g.stance.brace_at_target, "Stance"),
    Mechanism.HOLD_SUPPORT: Switch("gait.stance.hold_support", lambda g: g.stance.hold_support, "Stance"),
    Mechanism.LOAD_SHARING: Switch("gait.stance.load_gain_m",       # > 0, and with hold_support
                                   lambda g: g.stance.hold_support and g.stance.load_gain_m > 0.0,
                                   "Load sharing"),
    Mechanism.APPROACH_FROM_ABOVE: Switch("gait.landing.approach_height_m",
                                          lambda g: g.landing.approach_height_m > 0.0, "Approach from above"),
    Mechanism.LANDING_SEARCH: Switch(None, lambda g: True, "Landing search"),
    Mechanism.LIFT_WHEN_FORE_READY: Switch("gait.lift_when_fore_ready", lambda g: g.lift_when_fore_ready,
                                           "Lift only when the fore point is in reach"),
    Mechanism.FORE_READY_TIMEOUT: Switch("gait.fore_ready_timeout_s",
                                         lambda g: g.lift_when_fore_ready and g.fore_ready_timeout_s > 0.0,
                                         "Lift only when the fore point is in reach"),
    Mechanism.FORE_READY_LATCH: Switch("gait.fore_ready_latch",
                                       lambda g: g.lift_when_fore_ready and g.fore_ready_timeout_s > 0.0
                                       and g.fore_ready_latch, "Lift only when the fore point is in reach"),
    Mechanism.REACH_TIMEOUT: Switch("gait.allocation.reach_timeout_s",
                                    lambda g: g.allocation.reach_timeout_s > 0.0, "P_new_1 in A_1"),
    Mechanism.MIDAIR_TIMEOUT: Switch("gait.midair_timeout_s", lambda g: g.midair_timeout_s > 0.0,
                                     "Midair timeout"),
    # the older holds act only without heading tracking, which supersedes them
    Mechanism.HEADING_HOLD: Switch("gait.propulsion.heading_gain_m_per_rad",
                                   lambda g: g.propulsion.heading_gain_m_per_rad > 0.0
                                   and not g.steering.heading_tracking, "Heading"),
    Mechanism.POINT_HEADING_HOLD: Switch("gait.allocation.hold_heading",
                                         lambda g: g.allocation.hold_heading and not g.steering.heading_tracking,
                                         "Heading"),
    Mechanism.HEADING_TRACKING: Switch("gait.steering.heading_tracking", lambda g: g.steering.heading_tracking,
                                       "Heading tracking"),
    Mechanism.DELTA_RELAY_EVERY_TICK: Switch("gait.steering.delta_relay",
                                             lambda g: g.steering.delta_relay != "touchdown", "Delta relay"),
    Mechanism.SYMMETRIC_RELAY: Switch("gait.steering.delta_relay",
                                      lambda g: g.steering.delta_relay == "symmetric", "Delta relay"),
    Mechanism.REST_WHEN_STOPPED: Switch("gait.steering.rest_when_stopped", lambda g: g.steering.rest_when_stopped,
                                        "Stop"),
    Mechanism.REST_DAMPING: Switch("gait.kd_at_rest", lambda g: g.steering.rest_when_stopped and g.kd_at_rest > 0.0,
                                   "Stop"),
    Mechanism.REST_LANDING_BELOW: Switch("gait.steering.rest_landing",
                                         lambda g: g.steering.rest_when_stopped and g.steering.rest_landing == "below",
                                         "Stop"),
    Mechanism.REST_YAW_HOLD: Switch("gait.steering.rest_yaw_hold_radius_m",
                                    lambda g: g.steering.rest_when_stopped and g.steering.rest_yaw_hold_radius_m > 0.0,
                                    "Stop"),
}


def mechanisms_of(gait) -> frozenset[Mechanism]:
    """The mechanisms a gait configuration switches on."""
    return frozenset(m for m, switch in SWITCHES.items() if switch.on(gait))


# ----------------------------------------------------------------------------- mode 4

def _partner_swinging(partner: InMode4 | None) -> bool:
    return partner is not None and not partner.in_mode_4


class StanceMechanism:
    """One of our additions to eq. (5): takes the set point so far, returns the next."""
    mechanism: Mechanism

    def reset(self) -> None:
        """A new stance phase begins (touchdown)."""

    def apply(self, state: LegState, partner: InMode4 | None, desired: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class SingleStanceHold(StanceMechanism):
    """While the coupled leg is not in mode 4, hold the tip: one leg pushing alone, off the
    centre line, yaws its trunk at every swing of the other."""
    mechanism = Mechanism.SINGLE_STANCE_HOLD

    def apply(self, state, partner, desired):
        return np.array(state.tip_position, dtype=float) if _partner_swinging(partner) else desired


class BraceAtTarget(StanceMechanism):
    """A tip that has reached or passed P_target is pulled back toward it with a lead of
    up to ``max_lead``, so that the other legs cannot drag it out of its area."""
    mechanism = Mechanism.BRACE_AT_TARGET

    def __init__(self, target: np.ndarray, side: Side, max_lead: float):
        self.target, self.side, self.max_lead = target, side, max_lead

    def apply(self, state, partner, desired):
        if modes.behind_target(state.tip_position, self.target, self.side):
            return modes.stance_desired_point(state.tip_position, self.target, self.max_lead)
        return desired


class HoldSupport(StanceMechanism):
    """Move the set point along gravity (the trunk's own attitude) so that the leg origin
    stays ``depth`` above the contact; the depth starts where the tip landed and approaches
    L_z/2 -- P_target's depth -- by at most support_rate_m per tick.  (The lead of eq. (5)
    gives no stiffness across its direction: a set point riding on a sagging tip lets the
    trunk down.)"""
    mechanism = Mechanism.HOLD_SUPPORT

    def __init__(self, stance, target: np.ndarray, side: Side):
        self.stance, self.side = stance, side
        self.goal = float(target[2])
        self.depth: float | None = None

    def reset(self) -> None:
        self.depth = None

    def apply(self, state, partner, desired):
        down = modes.down_in_leg_frame(state.trunk_orientation, self.side)
        if self.depth is None:            # first stance tick: start where the tip is
            self.depth = dot(state.tip_position, down)
            self._start(state)
        self.depth = self._next_depth(state, partner)
        return modes.hold_support_depth(desired, down, self.depth)

    def _start(self, state: LegState) -> None:
        pass

    def _next_depth(self, state: LegState, partner: InMode4 | None) -> float:
        step = self.stance.support_rate_m
        return self.depth + min(step, max(-step, self.goal - self.depth))


class LoadSharing(HoldSupport):
    """Hold support whose depth also follows the leg's own filtered normal force toward
    its share of the weight: load_target_n, times load_single_stance_factor while the
    coupled leg is not in mode 4 (modes.load_shared_depth)."""
    mechanism = Mechanism.LOAD_SHARING

    def __init__(self, stance, target: np.ndarray, side: Side):
        super().__init__(stance, target, side)
        self.load = 0.0                   # filtered normal force [N]

    def _start(self, state: LegState) -> None:
        self.load = float(state.normal_force)

    def _next_depth(self, state, partner):
        stance = self.stance
        self.load = modes.filtered_load(self.load, float(state.normal_force), stance.load_filter)
        share = stance.load_target_n * (stance.load_single_stance_factor if _partner_swinging(partner) else 1.0)
        return modes.load_shared_depth(self.depth, self.load, self.goal, stance, share)


class StanceLaw:
    """Mode 4's set point: eq. (5), then ``mechanisms`` in order (none: the paper's law)."""

    def __init__(self, target: np.ndarray, mechanisms: Sequence[StanceMechanism] = ()):
        self.target = target
        self.mechanisms = tuple(mechanisms)

    @property
    def names(self) -> tuple[str, ...]:
        return ("eq5",) + tuple(m.mechanism.value for m in self.mechanisms)

    def reset(self) -> None:
        """Touchdown: a new stance phase."""
        for m in self.mechanisms:
            m.reset()

    def point(self, state: LegState, delta: float, partner: InMode4 | None) -> np.ndarray:
        """The desired tip of this stance tick, from the leg's own state, its Delta_i and
        its partner's In-Mode-4 message of the tick before."""
        desired = modes.stance_desired_point(state.tip_position, self.target, delta)   # eq. (5)
        for m in self.mechanisms:
            desired = m.apply(state, partner, desired)
        return desired


def stance_law(gait, side: Side, on: frozenset[Mechanism] | None = None) -> StanceLaw:
    """The stance law a gait configuration selects: eq. (5) and each stance mechanism on."""
    on = mechanisms_of(gait) if on is None else on
    target = modes.target_point(gait, side)
    stance = gait.stance
    parts: list[StanceMechanism] = []
    if Mechanism.SINGLE_STANCE_HOLD in on:
        parts.append(SingleStanceHold())
    if Mechanism.BRACE_AT_TARGET in on:
        parts.append(BraceAtTarget(target, side, stance.brace_max_lead_m))
    if Mechanism.LOAD_SHARING in on:
        parts.append(LoadSharing(stance, target, side))
    elif Mechanism.HOLD_SUPPORT in on:
        parts.append(HoldSupport(stance, target, side))
    return StanceLaw(target, parts)


# ----------------------------------------------------------------------------- mode 3

class ApproachLaw:
    """Mode 3's set point for P_new_i.

    Paper: P_new_i itself until touchdown (3 -> 4).  ``height`` > 0: P_new_i that far
    above (along the leg's z) until the tip is over it within midair_tolerance_m, then
    P_new_i -- the first legs' H of Fig. 10, legs 2..N's approach_from_above.  Landing
    search: once the tip has reached the aimed point without touchdown (terrain lower than
    the point, a tilted trunk) the aim goes on down along gravity at search_speed_mps, by
    at most max_search_m, instead of hovering there.
    """

    def __init__(self, gait, side: Side, height: float, control_dt_s: float):
        self.side, self.height = side, height
        self.tolerance = gait.midair_tolerance_m
        self.search_step = gait.landing.search_speed_mps * control_dt_s
        self.max_search = gait.landing.max_search_m
        self.search_depth = 0.0

    def reset(self) -> None:
        """Entering mode 3."""
        self.search_depth = 0.0

    def point(self, state: LegState, p_new: np.ndarray) -> np.ndarray:
        return self._landing_search(state, self._aim(state, p_new))

    def _aim(self, state: LegState, p_new: np.ndarray) -> np.ndarray:
        d = state.tip_position - p_new
        if self.height > 0.0 and math.hypot(float(d[0]), float(d[1])) > self.tolerance:
            return p_new - np.array([0.0, 0.0, self.height])
        return p_new

    def _landing_search(self, state: LegState, point: np.ndarray) -> np.ndarray:
        d = state.tip_position - point
        if self.search_depth > 0.0 or norm(d) < self.tolerance:
            self.search_depth = min(self.search_depth + self.search_step, self.max_search)
        down = modes.down_in_leg_frame(state.trunk_orientation, self.side)
        return point + self.search_depth * down
