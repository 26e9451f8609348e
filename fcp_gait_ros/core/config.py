"""Typed, frozen configuration of the robot (Table I), the gait (Table II) and the simulator.

The single source of the values is ``config/fcp_gait.yaml``, a ROS 2 parameter file
(``/**: ros__parameters: ...``). :func:`load_config` reads it into :class:`FcpConfig`;
:func:`flatten` and :func:`from_flat` convert between the dataclasses and the dotted
parameter names a ROS node declares, so the nodes and the pure core share one schema.

Every error names the file and the dotted key: an unknown key, a missing key, a value
of the wrong type, a non-positive length or mass, N < 3, or a control area the leg
cannot reach.  This module imports neither rclpy nor pybullet.
"""
from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

__all__ = [
    "ConfigError", "Box", "Tip", "Intersegment", "Materials", "RobotConfig",
    "ControlArea", "Allocation", "Propulsion", "GaitConfig", "OperatorConfig", "Perturbation", "SimConfig",
    "FcpConfig",
    "config_dir", "default_config_path", "paper_overlay_path", "load_config", "load_yaml_params", "from_flat", "flatten",
    "replace_flat",
]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, mistyped or physically impossible."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


def _positive(**extra: Any) -> Any:
    return field(metadata={"positive": True, **extra})


def _choice(*choices: str) -> Any:
    return field(metadata={"choices": choices})


@dataclass(frozen=True)
class Box:
    """A rigid link of Table I: length along its main axis, width, height, mass."""
    length_m: float = _positive()
    width_m: float = _positive()
    height_m: float = _positive()
    mass_kg: float = _positive()


@dataclass(frozen=True)
class Trunk:
    """The trunk of Table I: width (lateral) x depth (longitudinal) x height, mass."""
    width_m: float = _positive()
    depth_m: float = _positive()
    height_m: float = _positive()
    mass_kg: float = _positive()


@dataclass(frozen=True)
class Tip:
    """The rubber leg tip of Table I (a sphere)."""
    radius_m: float = _positive()
    mass_kg: float = _positive()


@dataclass(frozen=True)
class Intersegment:
    """Passive pitch and yaw spring-dampers between trunks (k_p, d_p, k_y, d_y of Table II)."""
    pitch_stiffness_nm_per_rad: float = _positive()
    pitch_damping_nms_per_rad: float = _positive()
    yaw_stiffness_nm_per_rad: float = _positive()
    yaw_damping_nms_per_rad: float = _positive()
    pitch_limit_rad: float = _positive()
    yaw_limit_rad: float = _positive()


@dataclass(frozen=True)
class Materials:
    """Friction and restitution (section VI: aluminium, rubber, asphalt)."""
    tip_friction: float = _positive()
    link_friction: float = _positive()
    ground_friction: float = _positive()
    tip_restitution: float = field(metadata={"min": 0.0})
    link_restitution: float = field(metadata={"min": 0.0})
    ground_restitution: float = field(metadata={"min": 0.0})
    tip_contact_stiffness_n_per_m: float = field(metadata={"min": 0.0})   # 0: rigid contact
    tip_contact_damping_ns_per_m: float = field(metadata={"min": 0.0})


@dataclass(frozen=True)
class RobotConfig:
    """Table I plus the geometric parameters W and L of Table II."""
    segments: int = field(metadata={"min": 3})
    trunk: Trunk
    link1: Box
    link2: Box
    link3: Box
    tip: Tip
    half_width_m: float = _positive()
    joint_offset_m: float = _positive()
    intersegment: Intersegment
    joint_lower_rad: tuple[float, float, float]
    joint_upper_rad: tuple[float, float, float]
    motor_torque_limit_nm: float = _positive()
    materials: Materials

    @property
    def link_lengths(self) -> tuple[float, float, float]:
        """(l1, l2, l3): motor axis to motor axis, and motor 3 to the tip centre [m]."""
        return (self.link1.length_m, self.link2.length_m, self.link3.length_m)

    @property
    def legs(self) -> int:
        return 2 * self.segments


@dataclass(frozen=True)
class ControlArea:
    """A_i: cuboid of L_x x L_y x L_z in the leg frame C_i (section II)."""
    lx_m: float = _positive()
    ly_m: float = _positive()
    lz_m: float = _positive()


@dataclass(frozen=True)
class Allocation:
    """New contact point of the first legs (section V.A; X_fr, Y_in, Y_out, H of Table II)."""
    front_x_m: float = _positive()
    inner_y_m: float = _positive()
    outer_y_m: float = _positive()
    obstacle_clearance_m: float = _positive()
    probe_spacing_m: float = _positive()
    reach_timeout_s: float = field(metadata={"min": 0.0})
    hold_heading: bool
    turn_rate_rad_per_s: float = _positive()


@dataclass(frozen=True)
class Propulsion:
    """Propulsion distance Delta_1 of the first legs (sections V.B and VI.B)."""
    straight_m: float = field(metadata={"min": 0.0})
    turn_fast_m: float = field(metadata={"min": 0.0})
    turn_slow_m: float = field(metadata={"min": 0.0})
    heading_gain_m_per_rad: float = field(metadata={"min": 0.0})


@dataclass(frozen=True)
class Stance:
    """Readings of the stance phase (eq. (5)) a dynamic body needs (docs/paper-notes.md)."""
    hold_support: bool
    support_rate_m: float = _positive()
    brace_at_target: bool
    brace_max_lead_m: float = _positive()
    propel_in_single_stance: bool
    load_gain_m: float = field(metadata={"min": 0.0})        # 0: hold L_z/2 only
    load_target_n: float = field(metadata={"min": 0.0})
    load_height_rate: float = field(metadata={"min": 0.0})
    load_filter: float = _positive()
    load_extend_m: float = field(metadata={"min": 0.0})
    load_retract_m: float = field(metadata={"min": 0.0})
    load_single_stance_factor: float = _positive()


@dataclass(frozen=True)
class Landing:
    """Mode 3 after P_new_i is reached without touchdown (docs/paper-notes.md)."""
    search_speed_mps: float = _positive()
    max_search_m: float = _positive()
    approach_height_m: float = field(metadata={"min": 0.0})


@dataclass(frozen=True)
class GaitConfig:
    """Table II and the thresholds sections III-IV leave implicit."""
    kp: float = _positive()
    kd: float = _positive()
    control_area: ControlArea
    midair_x_m: float = field(metadata={"min": 0.0})
    midair_y_m: float = _positive()
    midair_z_m: float = field(metadata={"min": 0.0})
    target_y_m: float = _positive()
    end_line_x_m: float = field(metadata={"min": 0.0})
    relay_offset_radius_m: float = field(metadata={"min": 0.0})
    allocation: Allocation
    propulsion: Propulsion
    stance: Stance
    landing: Landing
    midair_tolerance_m: float = _positive()
    lift_when_fore_ready: bool
    fore_ready_timeout_s: float = field(metadata={"min": 0.0})
    in_mode_4_guard: str = _choice("partner_in_stance", "literal")


@dataclass(frozen=True)
class OperatorConfig:
    """The operator node: the command before any input, and the /cmd_vel dead band."""
    initial_command: str = _choice("forward", "left", "right", "stop")
    twist_deadband: float = field(metadata={"min": 0.0})


@dataclass(frozen=True)
class Perturbation:
    """A seeded perturbation of a run's initial state (seed 0: none, the nominal start)."""
    seed: int = field(metadata={"min": 0})
    position_m: float = field(metadata={"min": 0.0})
    yaw_rad: float = field(metadata={"min": 0.0})
    joint_rad: float = field(metadata={"min": 0.0})


@dataclass(frozen=True)
class SimConfig:
    """Time steps and the lockstep protocol of the simulator."""
    physics_dt_s: float = _positive()
    control_dt_s: float = _positive()
    gravity_mps2: float = _positive()
    solver_iterations: int = field(metadata={"min": 1})
    contact_force_threshold_n: float = _positive()
    command_deadline_s: float = _positive()
    neighbour_deadline_s: float = _positive()
    pose_publish_period_ticks: int = field(metadata={"min": 1})
    marker_publish_period_ticks: int = field(metadata={"min": 1})
    tf_publish_period_ticks: int = field(metadata={"min": 1})
    joint_state_publish_period_ticks: int = field(metadata={"min": 1})
    imu_publish_period_ticks: int = field(metadata={"min": 1})
    perturbation: Perturbation

    @property
    def physics_steps_per_tick(self) -> int:
        return int(round(self.control_dt_s / self.physics_dt_s))


@dataclass(frozen=True)
class FcpConfig:
    """Everything a node of the graph needs: robot, gait and simulator parameters."""
    robot: RobotConfig
    gait: GaitConfig
    operator: OperatorConfig
    sim: SimConfig


# --------------------------------------------------------------------------- loading

def config_dir() -> Path:
    """The shipped config/ folder: the repository's, or the installed share folder."""
    here = Path(__file__).resolve().parent
    if (here.parent / "config" / "fcp_gait.yaml").is_file():
        return here.parent / "config"
    import sys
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
        _check_known(extra, flat, str(overlay))
        flat.update(extra)
        source = f"{source} + {overlay}"
    if overrides:
        _check_known(overrides, flat, f"{source} (overrides)")
        flat.update(overrides)
        source = f"{source} (with overrides)"
    return from_flat(flat, source=source)


def _check_known(extra: Mapping[str, Any], known: Mapping[str, Any], source: str) -> None:
    for key in extra:
        if key not in known:
            hint = _nearest(key, known)
            raise ConfigError(source, key, "unknown key" + (f" (did you mean '{hint}'?)" if hint else ""))


def _flatten_dict(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten_dict(value, name + "."))
        else:
            flat[name] = value
    return flat


def from_flat(flat: Mapping[str, Any], source: str = "<parameters>") -> FcpConfig:
    """Build :class:`FcpConfig` from dotted parameter names; every key must be known."""
    known = set(_schema(FcpConfig))
    unknown = sorted(set(flat) - known)
    if unknown:
        hint = _nearest(unknown[0], known)
        raise ConfigError(source, unknown[0], "unknown key" + (f" (did you mean '{hint}'?)" if hint else ""))
    missing = sorted(known - set(flat))
    if missing:
        raise ConfigError(source, missing[0], "missing key")
    cfg = _build(FcpConfig, flat, "", source)
    _check_consistency(cfg, source)
    return cfg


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
    flat = flatten(cfg)
    _check_known(overrides, flat, source)
    flat.update(overrides)
    return from_flat(flat, source=source)


def _schema(cls: type, prefix: str = "") -> dict[str, tuple[Any, Mapping[str, Any]]]:
    """Dotted name -> (type hint, field metadata) for every leaf of a dataclass tree."""
    hints = typing.get_type_hints(cls)
    out: dict[str, tuple[Any, Mapping[str, Any]]] = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            out.update(_schema(hint, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = (hint, f.metadata)
    return out


def _build(cls: type, flat: Mapping[str, Any], prefix: str, source: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(hint):
            kwargs[f.name] = _build(hint, flat, name + ".", source)
        else:
            kwargs[f.name] = _coerce(flat[name], hint, f.metadata, name, source)
    return cls(**kwargs)


_TYPE_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def _coerce(value: Any, hint: Any, meta: Mapping[str, Any], key: str, source: str) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(source, key, f"expected a list of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(v, a, meta, f"{key}[{i}]", source) for i, (v, a) in enumerate(zip(value, args)))
    if hint is float:
        # A YAML integer is accepted where a number is expected (600 for 600.0).
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected {_TYPE_NAMES[float]}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(source, key, f"must be finite, got {value!r}")
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected {_TYPE_NAMES[int]}, got {value!r}")
    elif hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected {_TYPE_NAMES[bool]}, got {value!r}")
    elif hint is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected {_TYPE_NAMES[str]}, got {value!r}")
    if meta.get("positive") and not value > 0:
        raise ConfigError(source, key, f"must be > 0, got {value!r}")
    if "min" in meta and value < meta["min"]:
        raise ConfigError(source, key, f"must be >= {meta['min']}, got {value!r}")
    if "choices" in meta and value not in meta["choices"]:
        raise ConfigError(source, key, f"must be one of {', '.join(meta['choices'])}; got {value!r}")
    return value


def _nearest(key: str, known: typing.Iterable[str]) -> str | None:
    import difflib
    match = difflib.get_close_matches(key, list(known), n=1, cutoff=0.75)
    return match[0] if match else None


def _check_consistency(cfg: FcpConfig, source: str) -> None:
    robot, gait, sim = cfg.robot, cfg.gait, cfg.sim
    for m, (lo, hi) in enumerate(zip(robot.joint_lower_rad, robot.joint_upper_rad), start=1):
        if not lo < hi:
            raise ConfigError(source, "robot.joint_lower_rad", f"motor {m}: lower limit {lo} is not below upper limit {hi}")
    steps = sim.control_dt_s / sim.physics_dt_s
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise ConfigError(source, "sim.control_dt_s",
                          f"must be a whole multiple of sim.physics_dt_s ({sim.physics_dt_s}), got {sim.control_dt_s}")
    if robot.half_width_m >= robot.trunk.width_m / 2:
        raise ConfigError(source, "robot.half_width_m", "leg origins must lie inside the trunk (W < trunk width / 2)")
    if robot.joint_offset_m <= robot.trunk.depth_m / 2:
        raise ConfigError(source, "robot.joint_offset_m", "the intersegment joint must lie outside the trunk (L > depth / 2)")
    mat = robot.materials
    if (mat.tip_contact_stiffness_n_per_m > 0.0) != (mat.tip_contact_damping_ns_per_m > 0.0):
        raise ConfigError(source, "robot.materials.tip_contact_stiffness_n_per_m",
                          "a compliant tip needs both a stiffness and a damping (or both 0 for a rigid "
                          f"contact), got {mat.tip_contact_stiffness_n_per_m} N/m and "
                          f"{mat.tip_contact_damping_ns_per_m} N s/m")
    stance = gait.stance
    if stance.load_filter > 1.0:
        raise ConfigError(source, "gait.stance.load_filter",
                          f"is the weight of a new force reading per tick, in (0, 1]; got {stance.load_filter}")
    if stance.load_gain_m > 0.0 and stance.load_target_n <= 0.0:
        raise ConfigError(source, "gait.stance.load_target_n",
                          "must be positive when gait.stance.load_gain_m shares the load")
    # The control area must be reachable (imported here: kinematics depends on this module).
    from fcp_gait_ros.core.control_area import unreachable_corners
    bad = unreachable_corners(cfg)
    if bad:
        corner = ", ".join(f"{c:+.3f}" for c in bad[0])
        raise ConfigError(source, "gait.control_area",
                          f"does not fit the leg's reach: corner ({corner}) m of the control area is out of "
                          f"reach of links {robot.link_lengths} m within the joint limits")
