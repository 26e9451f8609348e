"""Typed, frozen configuration of the robot (Table I), the gait (Table II) and the simulator.

The single source of the values is ``config/fcp_gait.yaml``, a ROS 2 parameter file
(``/**: ros__parameters: ...``). :func:`load_config` reads it into :class:`FcpConfig`;
:func:`flatten` and :func:`from_flat` convert between the models and the dotted
parameter names a ROS node declares, so the nodes and the pure core share one schema.

The schema is the models below (frozen pydantic dataclasses, :mod:`fcp_gait_ros.core.schema`):
each key is one annotated line with its type, its bounds and its description (the ROS
parameter's description); a model's ``_check`` holds the checks between keys.  A new
key is one line here and its value in ``config/fcp_gait.yaml``.

Every error is a :class:`ConfigError` naming the file and the dotted key: an unknown key
(with the nearest known one), a missing key, a value of the wrong type, a non-positive
length or mass, N < 3, or a control area the leg cannot reach.  This module imports
neither rclpy nor pybullet.
"""
# No "from __future__ import annotations": pydantic reads these annotations at class creation.
import dataclasses
import sys
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, model_validator
from pydantic.dataclasses import dataclass

from fcp_gait_ros.core.control_area import unreachable_corners
from fcp_gait_ros.core.errors import ConfigError, unknown_key_message
from fcp_gait_ros.core.schema import (
    SCHEMA,
    Flag,
    Integer,
    KeyedError,
    NonNegative,
    Number,
    Positive,
    doc,
    leaf_fields,
    validate,
    vector,
)

__all__ = [
    "ConfigError", "Box", "Trunk", "Tip", "Intersegment", "Materials", "RobotConfig",
    "ControlArea", "Allocation", "Propulsion", "Steering", "Stance", "Landing", "GaitConfig", "OperatorConfig",
    "Perturbation", "SimConfig", "FcpConfig",
    "config_dir", "default_config_path", "paper_overlay_path", "load_config", "load_yaml_params",
    "from_flat", "flatten", "replace_flat", "describe",
]


@dataclass(frozen=True, config=SCHEMA)
class Box:
    """A rigid link of Table I: length along its main axis, width, height, mass."""
    length_m: Annotated[Positive, doc("length along the link's axis (motor to motor; motor 3 to the tip centre) [m]")]
    width_m: Annotated[Positive, doc("width of the link [m]")]
    height_m: Annotated[Positive, doc("height of the link [m]")]
    mass_kg: Annotated[Positive, doc("mass of the link [kg]")]


@dataclass(frozen=True, config=SCHEMA)
class Trunk:
    """The trunk of Table I: width (lateral) x depth (longitudinal) x height, mass."""
    width_m: Annotated[Positive, doc("lateral size of a trunk (Table I) [m]")]
    depth_m: Annotated[Positive, doc("longitudinal size of a trunk (Table I) [m]")]
    height_m: Annotated[Positive, doc("height of a trunk (Table I) [m]")]
    mass_kg: Annotated[Positive, doc("mass of a trunk (Table I) [kg]")]


@dataclass(frozen=True, config=SCHEMA)
class Tip:
    """The rubber leg tip of Table I (a sphere)."""
    radius_m: Annotated[Positive, doc("radius of the rubber leg tip (Table I) [m]")]
    mass_kg: Annotated[Positive, doc("mass of the leg tip (Table I) [kg]")]


@dataclass(frozen=True, config=SCHEMA)
class Intersegment:
    """Passive pitch and yaw spring-dampers between trunks (k_p, d_p, k_y, d_y of Table II)."""
    pitch_stiffness_nm_per_rad: Annotated[Positive, doc("k_p of Table II: pitch stiffness of the intersegment joint "
                                                        "[N m/rad]")]
    pitch_damping_nms_per_rad: Annotated[Positive, doc("d_p of Table II: pitch damping of the intersegment joint [N m "
                                                       "s/rad]")]
    yaw_stiffness_nm_per_rad: Annotated[Positive, doc("k_y of Table II: yaw stiffness of the intersegment joint [N m/rad]")]
    yaw_damping_nms_per_rad: Annotated[Positive, doc("d_y of Table II: yaw damping of the intersegment joint [N m s/rad]")]
    pitch_limit_rad: Annotated[Positive, doc("|pitch| limit of the intersegment joint [rad]")]
    yaw_limit_rad: Annotated[Positive, doc("|yaw| limit of the intersegment joint [rad]")]


@dataclass(frozen=True, config=SCHEMA)
class Materials:
    """Friction and restitution (section VI: aluminium, rubber, asphalt)."""
    tip_friction: Annotated[Positive, doc("friction coefficient of the rubber tips (PyBullet multiplies the two bodies')")]
    link_friction: Annotated[Positive, doc("friction coefficient of the aluminium links and trunks")]
    ground_friction: Annotated[Positive, doc("friction coefficient of the ground and obstacles")]
    tip_restitution: Annotated[NonNegative, doc("restitution of the tips")]
    link_restitution: Annotated[NonNegative, doc("restitution of the links and trunks")]
    ground_restitution: Annotated[NonNegative, doc("restitution of the ground and obstacles")]
    tip_contact_stiffness_n_per_m: Annotated[NonNegative, doc("contact stiffness of a compliant tip; 0: PyBullet's "
                                                              "rigid contact [N/m]")]
    tip_contact_damping_ns_per_m: Annotated[NonNegative, doc("contact damping of a compliant tip; 0 with a rigid "
                                                             "contact [N s/m]")]


@dataclass(frozen=True, config=SCHEMA)
class RobotConfig:
    """Table I plus the geometric parameters W and L of Table II."""
    segments: Annotated[Integer, Field(ge=3), doc("N of Table II: number of segments (2N legs), at least 3")]
    trunk: Trunk
    link1: Box
    link2: Box
    link3: Box
    tip: Tip
    half_width_m: Annotated[Positive, doc("W of Table II: lateral offset of each leg origin from the centre line [m]")]
    joint_offset_m: Annotated[Positive, doc("L of Table II: trunk centre to intersegment joint centre [m]")]
    intersegment: Intersegment
    joint_lower_rad: Annotated[vector(3), doc("lower limits of motors 1..3 (angles of docs/kinematics.md) [rad]")]
    joint_upper_rad: Annotated[vector(3), doc("upper limits of motors 1..3 [rad]")]
    motor_torque_limit_nm: Annotated[Positive, doc("|tau_m| saturation of eq. (1); not in the paper [N m]")]
    materials: Materials

    @property
    def link_lengths(self) -> tuple[float, float, float]:
        """(l1, l2, l3): motor axis to motor axis, and motor 3 to the tip centre [m]."""
        return (self.link1.length_m, self.link2.length_m, self.link3.length_m)

    @property
    def legs(self) -> int:
        return 2 * self.segments

    @model_validator(mode="after")
    def _check(self) -> "RobotConfig":
        for m, (lo, hi) in enumerate(zip(self.joint_lower_rad, self.joint_upper_rad), start=1):
            if not lo < hi:
                raise KeyedError("joint_lower_rad", f"motor {m}: lower limit {lo} is not below upper limit {hi}")
        if self.half_width_m >= self.trunk.width_m / 2:
            raise KeyedError("half_width_m", "leg origins must lie inside the trunk (W < trunk width / 2)")
        if self.joint_offset_m <= self.trunk.depth_m / 2:
            raise KeyedError("joint_offset_m", "the intersegment joint must lie outside the trunk (L > depth / 2)")
        mat = self.materials
        if (mat.tip_contact_stiffness_n_per_m > 0.0) != (mat.tip_contact_damping_ns_per_m > 0.0):
            raise KeyedError("materials.tip_contact_stiffness_n_per_m",
                             "a compliant tip needs both a stiffness and a damping (or both 0 for a rigid "
                             f"contact), got {mat.tip_contact_stiffness_n_per_m} N/m and "
                             f"{mat.tip_contact_damping_ns_per_m} N s/m")
        return self


@dataclass(frozen=True, config=SCHEMA)
class ControlArea:
    """A_i: cuboid of L_x x L_y x L_z in the leg frame C_i (section II)."""
    lx_m: Annotated[Positive, doc("L_x of Table II: length of the control area A_i [m]")]
    ly_m: Annotated[Positive, doc("L_y of Table II: width of the control area A_i [m]")]
    lz_m: Annotated[Positive, doc("L_z of Table II: height of the control area A_i [m]")]


@dataclass(frozen=True, config=SCHEMA)
class Allocation:
    """New contact point of the first legs (section V.A; X_fr, Y_in, Y_out, H of Table II)."""
    front_x_m: Annotated[Positive, doc("X_fr of Table II: the new contact point lies this far ahead of the leg origin [m]")]
    inner_y_m: Annotated[Positive, doc("Y_in of Table II: lateral coordinate of the inner leg's point in a turn [m]")]
    outer_y_m: Annotated[Positive, doc("Y_out of Table II: lateral coordinate of the outer leg's point in a turn [m]")]
    obstacle_clearance_m: Annotated[Positive, doc("H of Table II: the tip passes this high above a new point on an "
                                                  "obstacle [m]")]
    probe_spacing_m: Annotated[Positive, doc("the height probe looks this far apart beyond the forward point; not in "
                                             "the paper [m]")]
    reach_timeout_s: Annotated[NonNegative, doc("after this long in mode 2, P_new_1 is pulled into A_1's footprint "
                                                "(0: wait for ever); not in the paper [s]")]
    hold_heading: Annotated[Flag, doc("turn the new points toward a reference heading; not in the paper")]
    turn_rate_rad_per_s: Annotated[Positive, doc("turn rate of the reference heading during left / right [rad/s]")]


@dataclass(frozen=True, config=SCHEMA)
class Propulsion:
    """Propulsion distance Delta_1 of the first legs (sections V.B and VI.B)."""
    straight_m: Annotated[NonNegative, doc("Delta_1 of both sides when walking straight (section VI.B) [m]")]
    turn_fast_m: Annotated[NonNegative, doc("Delta_1 of the outer side when turning (section VI.B) [m]")]
    turn_slow_m: Annotated[NonNegative, doc("Delta_1 of the inner side when turning (section VI.B) [m]")]
    heading_gain_m_per_rad: Annotated[NonNegative, doc("forward: Delta_1 -/+ this x heading error on the left / right "
                                                       "(0: the paper's open loop) [m/rad]")]


@dataclass(frozen=True, config=SCHEMA)
class Steering:
    """Closed-loop steering (ours, docs/paper-notes.md "Heading tracking"): the first legs track
    a desired heading psi* with Delta_1, the Delta relay and rest at Delta = 0."""
    heading_tracking: Annotated[Flag, doc("the first legs track psi* with Delta_1 every tick (false: the paper's "
                                          "open loop of VI.B)")]
    delta_relay: Annotated[Literal["touchdown", "every_tick", "symmetric"],
                           doc("touchdown: Delta_i := Delta_(i-1) at touchdown (V.B); every_tick: copied every "
                               "tick; symmetric: every tick, the first legs relay only the speed part")]
    asymmetry_decay: Annotated[NonNegative, Field(le=1), doc("every_tick: a rear leg takes its fore leg's Delta "
                                                             "asymmetry about the speed part times this (1: all)")]
    rest_when_stopped: Annotated[Flag, doc("a leg whose Delta_i is 0 does not leave stance (stop stops)")]
    rest_hold: Annotated[Literal["tip", "footprint", "ground"],
                         doc("at rest: hold the tip where it came to rest (tip), or only its (x, y) with the stance "
                             "law's depth, in the leg frame (footprint) or over the same ground spot (ground)")]
    rest_landing: Annotated[Literal["point", "below"],
                            doc("at rest, a leg in the air lands on P_new_i clamped into A_i (point), or straight "
                                "below its tip, that footprint clamped into A_i (below)")]
    rest_yaw_hold_radius_m: Annotated[NonNegative, doc("at rest, a desired tip this close to the coxa's yaw axis keeps "
                                                       "the measured yaw (0: only on the axis) [m]")]
    turn_allocation: Annotated[Flag, doc("tracking: allocate P_new_1 as Fig. 9's turn pair while r* != 0")]
    turn_rate_rad_per_s: Annotated[Positive, doc("r* of the words left / right [rad/s]")]
    max_turn_rate_rad_per_s: Annotated[Positive, doc("a Twist's angular.z is clamped to +-this [rad/s]")]
    kp_m_per_rad: Annotated[NonNegative, doc("Delta_1 asymmetry per rad of heading error [m/rad]")]
    kd_m_s_per_rad: Annotated[NonNegative, doc("... per rad/s of yaw-rate error (rate damping) [m s/rad]")]
    kff_m_s_per_rad: Annotated[NonNegative, doc("... per rad/s of commanded turn rate (feed-forward) [m s/rad]")]
    max_asymmetry_m: Annotated[NonNegative, doc("|Delta_1,right - Delta_1,left| / 2 stays within this [m]")]
    max_error_rad: Annotated[Positive, doc("the heading error of the P term is clipped to +-this [rad]")]
    min_propulsion_m: Annotated[NonNegative, doc("a walking first leg's Delta_1 stays >= this [m]")]
    max_propulsion_m: Annotated[Positive, doc("... and <= this [m]")]
    rate_filter_s: Annotated[NonNegative, doc("time constant of the sensed yaw rate's low-pass (0: none) [s]")]
    asymmetry_slew_m_per_s: Annotated[NonNegative, doc("the asymmetry u changes at most this fast (0: at once) [m/s]")]
    speed_table_mps: Annotated[tuple[Number, ...], doc("walking speeds of the measured speed table [m/s], increasing")]
    speed_table_delta_m: Annotated[tuple[Number, ...], doc("... and the symmetric Delta_1 that walks each [m]")]

    @model_validator(mode="after")
    def _check(self) -> "Steering":
        speeds, deltas = self.speed_table_mps, self.speed_table_delta_m
        if len(speeds) != len(deltas) or len(speeds) < 2:
            raise KeyedError("speed_table_delta_m", "needs >= 2 values, as many as speed_table_mps")
        if any(b <= a for a, b in zip(speeds, speeds[1:])) or speeds[0] <= 0.0:
            raise KeyedError("speed_table_mps", "must be positive and increase strictly")
        if any(b <= a for a, b in zip(deltas, deltas[1:])) or deltas[0] <= 0.0:
            raise KeyedError("speed_table_delta_m", "must be positive and increase strictly")
        if self.min_propulsion_m > self.max_propulsion_m:
            raise KeyedError("min_propulsion_m", "must be <= max_propulsion_m")
        return self

    @property
    def speed_range_mps(self) -> tuple[float, float]:
        return self.speed_table_mps[0], self.speed_table_mps[-1]


@dataclass(frozen=True, config=SCHEMA)
class Stance:
    """Readings of the stance phase (eq. (5)) a dynamic body needs (docs/paper-notes.md)."""
    hold_support: Annotated[Flag, doc("hold the leg origin L_z/2 above the contact along gravity")]
    support_rate_m: Annotated[Positive, doc("per tick, the held height moves toward L_z/2 by at most this [m]")]
    brace_at_target: Annotated[Flag, doc("a tip at or behind P_target is pulled back toward P_target")]
    brace_max_lead_m: Annotated[Positive, doc("... by a set point at most this far ahead of it [m]")]
    propel_in_single_stance: Annotated[Flag, doc("false: a leg whose coupled leg swings only holds (not in the paper)")]
    load_gain_m: Annotated[NonNegative, doc("load sharing: per tick, the held depth moves by this x the relative load "
                                            "error (0: off) [m]")]
    load_target_n: Annotated[NonNegative, doc("load sharing: the normal force a leg aims to carry [N]")]
    load_height_rate: Annotated[NonNegative, doc("load sharing: per tick, the held depth returns toward L_z/2 by this "
                                                 "fraction")]
    load_filter: Annotated[Positive, Field(le=1), doc("weight of a tick's normal force reading in the filtered load, "
                                                      "in (0, 1]")]
    load_extend_m: Annotated[NonNegative, doc("the held depth stays within L_z/2 + this [m]")]
    load_retract_m: Annotated[NonNegative, doc("... and L_z/2 - this [m]")]
    load_single_stance_factor: Annotated[Positive, doc("a leg whose coupled leg is not in mode 4 aims at this x "
                                                       "load_target_n")]

    @model_validator(mode="after")
    def _check(self) -> "Stance":
        if self.load_gain_m > 0.0 and self.load_target_n <= 0.0:
            raise KeyedError("load_target_n", "must be positive when gait.stance.load_gain_m shares the load")
        return self


@dataclass(frozen=True, config=SCHEMA)
class Landing:
    """Mode 3 after P_new_i is reached without touchdown (docs/paper-notes.md)."""
    search_speed_mps: Annotated[Positive, doc("the target then goes down along gravity at this speed [m/s]")]
    max_search_m: Annotated[Positive, doc("at most this far below P_new_i [m]")]
    approach_height_m: Annotated[NonNegative, doc("legs 2..N approach P_new_i from this high above it (0: straight at "
                                                  "it; not in the paper) [m]")]


@dataclass(frozen=True, config=SCHEMA)
class GaitConfig:
    """Table II and the thresholds sections III-IV leave implicit."""
    kp: Annotated[Positive, doc("K_p of eq. (1) [N m/rad]")]
    kd: Annotated[Positive, doc("K_d of eq. (1) [N m s/rad]")]
    kd_at_rest: Annotated[NonNegative, doc("K_d of eq. (1) on the motors of a leg at rest (Delta_i = 0 with "
                                           "steering.rest_when_stopped); 0: kd. Not in the paper [N m s/rad]")]
    control_area: ControlArea
    midair_x_m: Annotated[NonNegative, doc("X_up of Table II: P_up = (+-X_up, Y_up, -Z_up) [m]")]
    midair_y_m: Annotated[Positive, doc("Y_up of Table II [m]")]
    midair_z_m: Annotated[NonNegative, doc("Z_up of Table II [m]")]
    target_y_m: Annotated[Positive, doc("Y_tgt of Table II: P_target = (+-L_x/2, Y_tgt, L_z/2) [m]")]
    end_line_x_m: Annotated[NonNegative, doc("X_end of Table II: the End line of the end legs at x = +-X_end [m]")]
    relay_offset_radius_m: Annotated[NonNegative, doc("R of eq. (4) and Table II: a new contact point lies 2R behind "
                                                      "the fore leg's [m]")]
    allocation: Allocation
    propulsion: Propulsion
    steering: Steering
    stance: Stance
    landing: Landing
    midair_tolerance_m: Annotated[Positive, doc("mode 1 -> 2 when |tip - P_up| is below this; not in the paper [m]")]
    lift_when_fore_ready: Annotated[Flag, doc("leave mode 4 only when the fore contact point is in reach; not in the paper")]
    fore_ready_timeout_s: Annotated[NonNegative, doc("... or after waiting this long for it with the exit otherwise "
                                                     "due (0: wait for ever) [s]")]
    fore_ready_latch: Annotated[Flag, doc("a fore-ready wait that is over stays over until the leg leaves stance or "
                                          "its exit trigger drops (false: it restarts in the tick it ends); not in "
                                          "the paper")]
    midair_timeout_s: Annotated[NonNegative, doc("legs 2..N: approach the fore point clamped into A_i after waiting "
                                                 "this long at P_up with the fore leg standing (0: wait for ever; "
                                                 "not in the paper) [s]")]
    in_mode_4_guard: Annotated[Literal["partner_in_stance", "literal"], doc("partner_in_stance | literal "
                                                                            "(docs/paper-notes.md)")]


@dataclass(frozen=True, config=SCHEMA)
class OperatorConfig:
    """The operator node: the command before any input, and the /cmd_vel dead band."""
    initial_command: Annotated[Literal["forward", "left", "right", "stop"],
                               doc("forward | left | right | stop, in force before any teleop input")]
    twist_deadband: Annotated[NonNegative, doc("|angular.z| [rad/s] and linear.x [m/s] up to this count as zero (/cmd_vel)")]
    default_speed_mps: Annotated[Positive, doc("the walking speed of the words forward / left / right with "
                                               "gait.steering.heading_tracking [m/s]")]
    twist_reject_linear_mps: Annotated[Positive, doc("a Twist with |linear.x| above this is refused (absurd) [m/s]")]
    twist_reject_angular_rad_per_s: Annotated[Positive, doc("a Twist with |angular.z| above this is refused [rad/s]")]


@dataclass(frozen=True, config=SCHEMA)
class Perturbation:
    """A seeded perturbation of a run's initial state (seed 0: none, the nominal start)."""
    seed: Annotated[Integer, Field(ge=0), doc("0: the nominal start of section VI.A; S > 0: the perturbation drawn "
                                              "from seed S")]
    position_m: Annotated[NonNegative, doc("the robot's start position moves by up to this in x and y [m]")]
    yaw_rad: Annotated[NonNegative, doc("its start heading by up to this [rad]")]
    joint_rad: Annotated[NonNegative, doc("every motor's initial angle by up to this [rad]")]


@dataclass(frozen=True, config=SCHEMA)
class SimConfig:
    """Time steps and the lockstep protocol of the simulator."""
    physics_dt_s: Annotated[Positive, doc("dynamics step (section VI: 1 ms) [s]")]
    control_dt_s: Annotated[Positive, doc("controller sampling time, a whole multiple of physics_dt_s (section VI: 10 "
                                          "ms) [s]")]
    gravity_mps2: Annotated[Positive, doc("gravitational acceleration (section VI: 9.81) [m/s^2]")]
    solver_iterations: Annotated[Integer, Field(ge=1), doc("PyBullet's constraint solver iterations per step")]
    structure: Annotated[Literal["chain", "segments"], doc("chain | segments: the robot as one PyBullet multibody "
                                                           "(N <= 12) or one per segment joined by fixed constraints "
                                                           "(docs/simulation.md)")]
    contact_force_threshold_n: Annotated[Positive, doc("a tip is in contact above this normal force [N]")]
    contact_sensing: Annotated[Literal["last_step", "tick_mean"],
                               doc("last_step | tick_mean: a tip's sensed normal force is the terrain's force "
                                   "in the tick's last physics step, or its mean over the tick's steps "
                                   "(docs/simulation.md)")]
    command_deadline_s: Annotated[Positive, doc("wall-clock wait for a leg's command before reusing its last one [s]")]
    neighbour_deadline_s: Annotated[Positive, doc("wall-clock wait of a leg node for its neighbours' messages [s]")]
    lockstep_messages: Annotated[Literal["on_change", "every_tick"],
                                 doc("on_change | every_tick: a leg publishes its Contact and In-Mode-4 when they "
                                     "change, or every message after every tick (docs/graph.md)")]
    fore_position: Annotated[Literal["in_command", "topic"],
                             doc("in_command | topic: what a leg tells its rear leg (ForeLegPosition's content) "
                                 "rides in its LegCommand, which the rear leg reads too, or is a message of its "
                                 "own on the leg's position topic (docs/graph.md)")]
    pose_publish_period_ticks: Annotated[Integer, Field(ge=1), doc("trunk poses are published every this many ticks")]
    marker_publish_period_ticks: Annotated[Integer, Field(ge=1), doc("markers are published every this many ticks")]
    tf_publish_period_ticks: Annotated[Integer, Field(ge=1), doc("/tf is published every this many ticks")]
    joint_state_publish_period_ticks: Annotated[Integer, Field(ge=1), doc("/joint_states is published every this many "
                                                                          "ticks")]
    imu_publish_period_ticks: Annotated[Integer, Field(ge=1), doc("the head's Imu is published every this many ticks")]
    perturbation: Perturbation

    @property
    def physics_steps_per_tick(self) -> int:
        return int(round(self.control_dt_s / self.physics_dt_s))

    @model_validator(mode="after")
    def _check(self) -> "SimConfig":
        steps = self.control_dt_s / self.physics_dt_s
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise KeyedError("control_dt_s", f"must be a whole multiple of sim.physics_dt_s "
                                             f"({self.physics_dt_s}), got {self.control_dt_s}")
        return self


@dataclass(frozen=True, config=SCHEMA)
class FcpConfig:
    """Everything a node of the graph needs: robot, gait and simulator parameters."""
    robot: RobotConfig
    gait: GaitConfig
    operator: OperatorConfig
    sim: SimConfig

    @model_validator(mode="after")
    def _check(self) -> "FcpConfig":
        bad = unreachable_corners(self)
        if bad:
            corner = ", ".join(f"{c:+.3f}" for c in bad[0])
            raise KeyedError("gait.control_area",
                             f"does not fit the leg's reach: corner ({corner}) m of the control area is out of "
                             f"reach of links {self.robot.link_lengths} m within the joint limits")
        return self


# --------------------------------------------------------------------------- loading

def config_dir() -> Path:
    """The shipped config/ folder: the repository's, or the installed share folder."""
    repo = Path(__file__).resolve().parent.parent.parent / "config"
    if (repo / "fcp_gait.yaml").is_file():
        return repo
    return Path(sys.prefix) / "share" / "fcp_gait_ros" / "config"


def default_config_path() -> Path:
    """The shipped parameter file, config/fcp_gait.yaml."""
    return config_dir() / "fcp_gait.yaml"


def paper_overlay_path() -> Path:
    """config/paper.yaml: the paper's values where the shipped parameters deviate."""
    return config_dir() / "paper.yaml"


def load_yaml_params(path: str | Path) -> dict[str, Any]:
    """Read a ROS 2 parameter file and return its ``ros__parameters`` as a nested dict.

    Accepts the wildcard section ``/**`` (and node-name sections, which are merged in
    file order) or a bare mapping without the ROS wrapper.
    """
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ConfigError(source, "<file>", "no such parameter file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(source, "<file>", f"not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(source, "<file>", "expected a mapping at the top level")
    if any(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
        merged: dict[str, Any] = {}
        for node_name, section in data.items():
            if (not isinstance(section, dict) or "ros__parameters" not in section
                    or not isinstance(section["ros__parameters"], dict)):
                raise ConfigError(source, str(node_name), "expected a 'ros__parameters' mapping")
            _deep_merge(merged, section["ros__parameters"])
        return merged
    return data


def _deep_merge(into: dict[str, Any], other: Mapping[str, Any]) -> None:
    for key, value in other.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _deep_merge(into[key], value)
        else:
            into[key] = value


def load_config(path: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None,
                overlays: typing.Sequence[str | Path] = ()) -> FcpConfig:
    """Load and validate the parameter file (default: the shipped one).

    ``overlays`` are further parameter files holding only some keys (e.g.
    ``config/paper.yaml``, the paper's values where the shipped file deviates), merged in
    order like repeated ``--params-file`` arguments; every key they set must exist.
    ``overrides`` maps dotted names (``"gait.kp"``) to values applied last.
    """
    path = Path(path) if path is not None else default_config_path()
    flat = _flatten_dict(load_yaml_params(path))
    source = str(path)
    for overlay in overlays:
        extra = _flatten_dict(load_yaml_params(overlay))
        _check_known(extra, str(overlay))
        flat.update(extra)
        source = f"{source} + {overlay}"
    if overrides:
        _check_known(overrides, f"{source} (overrides)")
        flat.update(overrides)
        source = f"{source} (with overrides)"
    return from_flat(flat, source=source)


def _flatten_dict(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten_dict(value, name + "."))
        else:
            flat[name] = value
    return flat


_LEAVES = leaf_fields(FcpConfig)
# Every dotted name of the schema, sections too: the candidates of a misspelling's hint.
_NAMES = sorted(set(_LEAVES) | {key.rsplit(".", n)[0] for key in _LEAVES for n in range(1, key.count(".") + 1)})


def _check_known(flat: typing.Iterable[str], source: str) -> None:
    """ConfigError for the first dotted name that is not a key of the schema."""
    for key in flat:
        if key not in _LEAVES:
            raise ConfigError(source, key, unknown_key_message(key, _NAMES))


def from_flat(flat: Mapping[str, Any], source: str = "<parameters>") -> FcpConfig:
    """Build :class:`FcpConfig` from dotted parameter names; every key must be known."""
    _check_known(sorted(flat), source)
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = nested
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = value
    return validate(FcpConfig, nested, source, ConfigError)


def flatten(cfg: FcpConfig) -> dict[str, Any]:
    """The inverse of :func:`from_flat`: dotted name -> value (tuples as lists)."""
    out: dict[str, Any] = {}

    def walk(obj: Any, prefix: str) -> None:
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, f"{prefix}{f.name}.")
            else:
                out[f"{prefix}{f.name}"] = list(value) if isinstance(value, tuple) else value
    walk(cfg, "")
    return out


def replace_flat(cfg: FcpConfig, overrides: Mapping[str, Any], source: str = "<overrides>") -> FcpConfig:
    """A copy of ``cfg`` with dotted-name overrides applied and validated."""
    _check_known(overrides, source)
    return from_flat({**flatten(cfg), **overrides}, source=source)


def describe() -> dict[str, str]:
    """Dotted key -> its description in the schema (a ROS parameter's description)."""
    return {key: info.description or "" for key, info in _LEAVES.items()}
