"""ROS parameters of every node: the whole config schema, declared and typed.

Every node of the graph declares every dotted name of :func:`fcp_gait_ros.core.config.flatten`
(``gait.kp``, ``robot.segments``, ...) with its type and a descriptor (the key's
description in the schema, :func:`fcp_gait_ros.core.config.describe`; read-only: the
configuration is frozen for a run),
plus its own extras (a leg: ``segment`` and ``side``).  Values come from the parameter
files given with ``--ros-args --params-file`` and from ``-p name:=value`` overrides;
without any, the shipped config/fcp_gait.yaml.  An override that names no declared
parameter (a misspelling) is an error naming it, never silently ignored; the values
are then validated by :func:`fcp_gait_ros.core.config.from_flat` (ConfigError names the key).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from fcp_gait_ros.core.config import FcpConfig, describe, flatten, from_flat, load_config
from fcp_gait_ros.core.errors import FcpInputError, nearest

__all__ = ["ParameterError", "declare_config", "check_overrides"]

# Parameters rclpy itself declares on every node.
_RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


class ParameterError(FcpInputError):
    """An undeclared (misspelled) parameter override or a parameter of the wrong type."""

    def __init__(self, message: str):
        super().__init__("", "", message)


def _descriptor(name: str, value: Any, description: str) -> ParameterDescriptor:
    ptype = Parameter.Type.from_parameter_value(value)
    return ParameterDescriptor(name=name, type=ptype.value, read_only=True, description=description)


def _coerce_override(node, name: str, expected: Any) -> None:
    """An integer override of a float parameter (``gait.kp:=600``) is taken as a float,
    like config/fcp_gait.yaml accepts 600 for 600.0; integer lists for float lists too."""
    override = node._parameter_overrides.get(name)
    if override is None:
        return
    value = override.value
    if isinstance(expected, float) and isinstance(value, int) and not isinstance(value, bool):
        node._parameter_overrides[name] = Parameter(name, value=float(value))
    elif (isinstance(expected, list) and expected and isinstance(expected[0], float)
          and isinstance(value, (list, tuple)) and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        node._parameter_overrides[name] = Parameter(name, value=[float(v) for v in value])


def check_overrides(node, declared: set[str]) -> None:
    """Raise ParameterError if an override names no declared parameter."""
    unknown = sorted(set(node._parameter_overrides) - declared - _RCLPY_PARAMETERS)
    if unknown:
        hints = []
        for u in unknown:
            near = nearest(u, declared)
            hints.append(f"'{u}'" + (f" (did you mean '{near}'?)" if near else ""))
        raise ParameterError(
            f"node {node.get_fully_qualified_name()}: unknown parameter{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(hints)}: not declared by this node (see config/fcp_gait.yaml)")


def declare_config(node, extras: Mapping[str, tuple[Any, str]] | None = None,
                   defaults: FcpConfig | None = None) -> tuple[FcpConfig, dict[str, Any]]:
    """Declare the config schema (and ``extras``: name -> (default, description)) on
    ``node``; return the validated FcpConfig and the extras' values.

    Raises ParameterError (undeclared override, wrong type) or ConfigError (a value
    fails validation; the message names the key).
    """
    defaults = defaults if defaults is not None else load_config()
    flat_defaults = flatten(defaults)
    extras = dict(extras or {})
    declared = set(flat_defaults) | set(extras)
    # Check first: a misspelling is reported as such rather than as a side effect.
    check_overrides(node, declared)
    descriptions = describe()
    values: dict[str, Any] = {}
    for name, default in list(flat_defaults.items()) + [(k, v[0]) for k, v in extras.items()]:
        _coerce_override(node, name, default)
        description = extras[name][1] if name in extras else descriptions[name]
        try:
            p = node.declare_parameter(name, default, _descriptor(name, default, description))
        except InvalidParameterTypeException:
            override = node._parameter_overrides.get(name)
            got = override.value if override is not None else "?"
            raise ParameterError(f"node {node.get_fully_qualified_name()}: parameter '{name}': "
                                 f"expected {type(default).__name__}, got {got!r}") from None
        except InvalidParameterValueException as exc:
            raise ParameterError(f"node {node.get_fully_qualified_name()}: parameter '{name}': {exc}") from None
        value = p.value
        if isinstance(default, list):
            value = list(value)
        values[name] = value
    flat = {k: values[k] for k in flat_defaults}
    source = f"parameters of {node.get_fully_qualified_name()}"
    cfg = from_flat(flat, source=source)
    return cfg, {k: values[k] for k in extras}
