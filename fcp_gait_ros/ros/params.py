"""ROS parameters of every node: the whole config schema, declared and typed.

Every node of the graph declares every dotted name of :func:`fcp_gait_ros.core.config.flatten`
(``gait.kp``, ``robot.segments``, ...) with its type and a descriptor (the comment of
that key in config/fcp_gait.yaml, read-only: the configuration is frozen for a run),
plus its own extras (a leg: ``segment`` and ``side``).  Values come from the parameter
files given with ``--ros-args --params-file`` and from ``-p name:=value`` overrides;
without any, the shipped config/fcp_gait.yaml.  An override that names no declared
parameter (a misspelling) is an error naming it, never silently ignored; the values
are then validated by :func:`fcp_gait_ros.core.config.from_flat` (ConfigError names the key).
"""
from __future__ import annotations

import difflib
import re
from functools import lru_cache
from typing import Any, Mapping

from fcp_gait_ros.core.config import FcpConfig, default_config_path, flatten, from_flat, load_config

__all__ = ["ParameterError", "declare_config", "yaml_comments", "check_overrides"]

# Parameters rclpy itself declares on every node.
_RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


class ParameterError(ValueError):
    """An undeclared (misspelled) parameter override or a parameter of the wrong type."""


def _nearest(key: str, known) -> str | None:
    match = difflib.get_close_matches(key, list(known), n=1, cutoff=0.75)
    return match[0] if match else None


@lru_cache(maxsize=1)
def yaml_comments() -> dict[str, str]:
    """Dotted key -> the comment after it in config/fcp_gait.yaml (descriptions)."""
    out: dict[str, str] = {}
    try:
        lines = default_config_path().read_text().splitlines()
    except OSError:
        return out
    stack: list[tuple[int, str]] = []
    for line in lines:
        m = re.match(r"^(\s*)([A-Za-z_][\w]*):(.*)$", line)
        if not m:
            continue
        indent, key, rest = len(m.group(1)), m.group(2), m.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        value, _, comment = rest.partition("#")
        path = ".".join([k for _, k in stack] + [key])
        if value.strip():
            out[path] = comment.strip()
        else:
            stack.append((indent, key))
    # drop the ROS wrapper "/**.ros__parameters." (the regex does not match "/**:")
    return {k.split("ros__parameters.", 1)[-1]: v for k, v in out.items()}


def _descriptor(name: str, value: Any, description: str = ""):
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter
    ptype = Parameter.Type.from_parameter_value(value)
    return ParameterDescriptor(name=name, type=ptype.value, read_only=True,
                               description=description or yaml_comments().get(name, ""))


def _coerce_override(node, name: str, expected: Any) -> None:
    """An integer override of a float parameter (``gait.kp:=600``) is taken as a float,
    like config/fcp_gait.yaml accepts 600 for 600.0; integer lists for float lists too."""
    from rclpy.parameter import Parameter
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
            near = _nearest(u, declared)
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
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    defaults = defaults if defaults is not None else load_config()
    flat_defaults = flatten(defaults)
    extras = dict(extras or {})
    declared = set(flat_defaults) | set(extras)
    # Check first: a misspelling is reported as such rather than as a side effect.
    check_overrides(node, declared)
    values: dict[str, Any] = {}
    for name, default in list(flat_defaults.items()) + [(k, v[0]) for k, v in extras.items()]:
        _coerce_override(node, name, default)
        description = extras[name][1] if name in extras else ""
        try:
            p = node.declare_parameter(name, default, _descriptor(name, default, description))
        except InvalidParameterTypeException as exc:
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
