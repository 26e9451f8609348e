"""Command-line values every program shares (launcher, simulator node, report, tools).

* :func:`resolve_scenario`: a scenario name or file, with ``--seed`` applied;
* :func:`parse_param_overrides`: ``key:=value`` strings (YAML values, like ``ros2 run
  ... -p``) into a dict;
* :func:`parse_times`, :func:`ticks_for`: sim times and tick counts.

A value that cannot be used raises :class:`~fcp_gait_ros.core.errors.OptionError` (one of the
:class:`~fcp_gait_ros.core.errors.FcpInputError` family, like ConfigError and ScenarioError).

Pure: no rclpy, no pybullet.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Iterable
from typing import Any

import yaml

from fcp_gait_ros.core.errors import OptionError, ScenarioError
from fcp_gait_ros.core.scenario import HeightfieldTerrain, Scenario, load_scenario

__all__ = ["resolve_scenario", "parse_param_overrides", "ticks_for", "parse_times", "OptionError"]


def resolve_scenario(spec: str, seed: int | None = None) -> Scenario:
    """Load a scenario (``flat``, ``config/scenarios/rough.yaml``...); ``seed`` replaces a
    heightfield's seed (ScenarioError if the terrain has none)."""
    scenario = load_scenario(spec)
    if seed is not None:
        terrain = scenario.terrain
        if not isinstance(terrain, HeightfieldTerrain):
            raise ScenarioError(scenario.source, "terrain.seed",
                                f"--seed applies to a heightfield terrain; this one is {terrain.type!r}")
        scenario = dataclasses.replace(scenario, terrain=dataclasses.replace(terrain, seed=int(seed)))
    return scenario


def parse_param_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["gait.kp:=500.0", "robot.segments:=6"]`` -> ``{"gait.kp": 500.0, ...}``.

    The value is read as YAML (as ROS reads ``-p``): ``500`` is an int, ``500.0`` a
    float, ``[1, 2]`` a list, ``forward`` a string.
    """
    out: dict[str, Any] = {}
    for item in items:
        if ":=" not in item:
            raise OptionError(f"parameter override {item!r}: expected key:=value")
        key, text = item.split(":=", 1)
        key = key.strip()
        if not key:
            raise OptionError(f"parameter override {item!r}: empty key")
        try:
            out[key] = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise OptionError(f"parameter override {item!r}: value is not valid YAML ({exc})") from None
    return out


def parse_times(text: str) -> list[float]:
    """argparse type of ``T,T,...``: comma-separated sim times [s], each >= 0."""
    try:
        times = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated seconds, got {text!r}") from None
    if not times or any(not (t >= 0 and math.isfinite(t)) for t in times):
        raise argparse.ArgumentTypeError(f"expected one or more times >= 0, got {text!r}")
    return times


def ticks_for(duration_s: float, control_dt_s: float) -> int:
    """Number of control ticks of a run of ``duration_s`` (at least 1)."""
    if not duration_s > 0:
        raise OptionError(f"duration must be > 0 s, got {duration_s}")
    return max(1, int(round(duration_s / control_dt_s)))


