"""Pure helpers of the launcher and the simulator node (no rclpy, no pybullet).

* :func:`resolve_scenario`: a scenario name or file, with ``--seed`` applied;
* :func:`parse_param_overrides`: ``key:=value`` strings (YAML values, like ``ros2 run
  ... -p``) into a dict;
* :func:`default_run_dir`: ``runs/<scenario>-<timestamp>``.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, Iterable, Optional

import yaml

from fcp_gait_ros.scenario import HeightfieldTerrain, Scenario, ScenarioError, load_scenario

__all__ = ["resolve_scenario", "parse_param_overrides", "default_run_dir", "ticks_for", "parse_times", "OptionError",
           "write_run_outputs"]


class OptionError(ValueError):
    """A command-line value that cannot be used (the message says which)."""


def resolve_scenario(spec: str, seed: Optional[int] = None) -> Scenario:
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


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{scenario_name}-{stamp}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = Path(f"{base}-{n}")
    return path


def parse_times(text: str) -> list[float]:
    """argparse type of ``T,T,...``: comma-separated sim times [s], each >= 0."""
    import argparse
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


def write_run_outputs(run, summary: dict, run_dir: Optional[Path], summary_path: Optional[Path] = None) -> None:
    """summary.json and history.npz into the run folder (and the summary to ``summary_path``)."""
    text = json.dumps(summary, indent=2) + "\n"
    if run_dir is not None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "summary.json").write_text(text)
        run.write_history(run_dir / "history.npz")
        run.write_snapshots(run_dir / "snapshots.npz")
    if summary_path is not None:
        summary_path = Path(summary_path)
        summary_path.parent.mkdir(parents=True, exist_ok=True)
        summary_path.write_text(text)
