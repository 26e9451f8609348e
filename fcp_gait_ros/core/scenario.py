"""Scenario files (``config/scenarios/*.yaml``): the terrain and the teleop commands of a run.

Schema (extended backward-compatibly; docs/simulation.md, "Terrains")::

    name: stairs              # string, required
    description: ...          # string, optional
    duration_s: 120.0         # > 0, required
    terrain:                  # required
      type: stairs            # flat | stairs | heightfield | box
      ...                     # the keys of that type, below
    commands:                 # required list (may be empty), strictly increasing t
      - {t: 0.0, command: forward}    # forward | left | right | stop

Terrain keys (lengths in m; x is measured from the head trunk's initial centre along
the initial heading, y to its left; "opt" keys have the default shown):

* ``flat``: none.
* ``stairs``: ``start_x_m`` (first riser), ``steps`` (>= 1), ``rise_m``, ``run_m``;
  opt ``width_m`` 4.0, ``top_run_m`` (= run_m; length of the top tread).
* ``heightfield``: ``amplitude_m`` (heights within +-a), ``seed`` (int); opt
  ``start_x_m`` 0.5 (rough ground begins there; flat behind it), ``size_m`` [8.0, 4.0]
  (length and width of the rough patch), ``resolution_m`` 0.05, ``feature_m`` 0.2
  (spacing of the random control points the surface interpolates).
* ``box``: ``size_m`` [x, y, z], ``position_m`` [x, y] (centre of its footprint).

Before the first command (and with an empty list) the robot is commanded ``stop``.
Every error is a :class:`ScenarioError` naming the file and the key.  Pure module:
no rclpy, no pybullet.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Union

import yaml

from fcp_gait_ros.core.allocation import COMMAND_WORDS
from fcp_gait_ros.core.messages import Command

__all__ = ["ScenarioError", "FlatTerrain", "StairsTerrain", "HeightfieldTerrain", "BoxTerrain",
           "Terrain", "TimedCommand", "Scenario", "TERRAIN_TYPES", "load_scenario",
           "parse_scenario", "scenario_dir", "scenario_path", "list_scenarios"]


class ScenarioError(ValueError):
    """A scenario file is malformed: the message names the file and the key."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


@dataclass(frozen=True)
class FlatTerrain:
    type: str = field(default="flat", init=False)


@dataclass(frozen=True)
class StairsTerrain:
    start_x_m: float
    steps: int
    rise_m: float
    run_m: float
    width_m: float = 4.0
    top_run_m: float | None = None       # None: run_m
    type: str = field(default="stairs", init=False)

    @property
    def top_run(self) -> float:
        return self.run_m if self.top_run_m is None else self.top_run_m

    @property
    def top_height_m(self) -> float:
        return self.steps * self.rise_m


@dataclass(frozen=True)
class HeightfieldTerrain:
    amplitude_m: float
    seed: int
    start_x_m: float = 0.5
    size_m: tuple[float, float] = (8.0, 4.0)
    resolution_m: float = 0.05
    feature_m: float = 0.2
    type: str = field(default="heightfield", init=False)


@dataclass(frozen=True)
class BoxTerrain:
    size_m: tuple[float, float, float]
    position_m: tuple[float, float]
    type: str = field(default="box", init=False)


Terrain = Union[FlatTerrain, StairsTerrain, HeightfieldTerrain, BoxTerrain]


@dataclass(frozen=True)
class TimedCommand:
    t: float            # sim time [s] from which the command holds
    command: str        # forward | left | right | stop

    @property
    def value(self) -> Command:
        return COMMAND_WORDS[self.command]


@dataclass(frozen=True)
class Scenario:
    name: str
    duration_s: float
    terrain: Terrain
    commands: tuple[TimedCommand, ...]
    description: str = ""
    source: str = "<scenario>"

    def command_at(self, t: float) -> str:
        """The command word in force at sim time t (``stop`` before the first one)."""
        word = "stop"
        for c in self.commands:
            if c.t <= t + 1e-9:
                word = c.command
            else:
                break
        return word


# key -> (kind, required, default); kinds: "pos" (> 0), "nonneg" (>= 0), "num",
# "int>=1", "int", "vec2pos", "vec3pos", "vec2"
_TERRAIN_KEYS: dict[str, dict[str, tuple[str, bool, Any]]] = {
    "flat": {},
    "stairs": {"start_x_m": ("nonneg", True, None), "steps": ("int>=1", True, None),
               "rise_m": ("pos", True, None), "run_m": ("pos", True, None),
               "width_m": ("pos", False, 4.0), "top_run_m": ("pos", False, None)},
    "heightfield": {"amplitude_m": ("nonneg", True, None), "seed": ("int", True, None),
                    "start_x_m": ("nonneg", False, 0.5), "size_m": ("vec2pos", False, (8.0, 4.0)),
                    "resolution_m": ("pos", False, 0.05), "feature_m": ("pos", False, 0.2)},
    "box": {"size_m": ("vec3pos", True, None), "position_m": ("vec2", True, None)},
}
_TERRAIN_CLASSES = {"flat": FlatTerrain, "stairs": StairsTerrain,
                    "heightfield": HeightfieldTerrain, "box": BoxTerrain}
TERRAIN_TYPES = tuple(_TERRAIN_KEYS)
_TOP_KEYS = {"name": True, "description": False, "duration_s": True, "terrain": True, "commands": True}


def _number(value: Any, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(source, key, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(source, key, f"must be finite, got {value!r}")
    return value


def _check_keys(data: Mapping, allowed: Mapping[str, bool], source: str, prefix: str) -> None:
    for k in data:
        if not isinstance(k, str) or k not in allowed:
            import difflib
            hint = difflib.get_close_matches(str(k), list(allowed), n=1, cutoff=0.7)
            raise ScenarioError(source, f"{prefix}{k}", "unknown key"
                                + (f" (did you mean '{prefix}{hint[0]}'?)" if hint else
                                   f"; known keys: {', '.join(allowed) or 'none'}"))
    for k, required in allowed.items():
        if required and k not in data:
            raise ScenarioError(source, f"{prefix}{k}", "missing key")


def _value(kind: str, value: Any, source: str, key: str) -> Any:
    if kind in ("pos", "nonneg", "num"):
        v = _number(value, source, key)
        if kind == "pos" and not v > 0:
            raise ScenarioError(source, key, f"must be > 0, got {value!r}")
        if kind == "nonneg" and v < 0:
            raise ScenarioError(source, key, f"must be >= 0, got {value!r}")
        return v
    if kind in ("int", "int>=1"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(source, key, f"expected an integer, got {value!r}")
        if kind == "int>=1" and value < 1:
            raise ScenarioError(source, key, f"must be >= 1, got {value!r}")
        return value
    n = int(kind[3])
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ScenarioError(source, key, f"expected a list of {n} numbers, got {value!r}")
    out = tuple(_number(v, source, f"{key}[{i}]") for i, v in enumerate(value))
    if kind.endswith("pos"):
        for i, v in enumerate(out):
            if not v > 0:
                raise ScenarioError(source, f"{key}[{i}]", f"must be > 0, got {v!r}")
    return out


def _terrain(data: Any, source: str) -> Terrain:
    if not isinstance(data, Mapping):
        raise ScenarioError(source, "terrain", f"expected a mapping, got {data!r}")
    if "type" not in data:
        raise ScenarioError(source, "terrain.type", "missing key")
    kind = data["type"]
    if kind not in _TERRAIN_KEYS:
        raise ScenarioError(source, "terrain.type",
                            f"unknown terrain type {kind!r}; expected one of: {', '.join(TERRAIN_TYPES)}")
    spec = _TERRAIN_KEYS[kind]
    _check_keys(data, {"type": True, **{k: req for k, (_, req, _) in spec.items()}}, source, "terrain.")
    kwargs = {}
    for k, (vkind, _, default) in spec.items():
        kwargs[k] = _value(vkind, data[k], source, f"terrain.{k}") if k in data else default
    if kind == "heightfield":
        if kwargs["resolution_m"] > min(kwargs["size_m"]) / 2:
            raise ScenarioError(source, "terrain.resolution_m", "must be at most half of the patch size")
        if kwargs["feature_m"] < kwargs["resolution_m"]:
            raise ScenarioError(source, "terrain.feature_m", "must be >= terrain.resolution_m")
    return _TERRAIN_CLASSES[kind](**kwargs)


def _commands(data: Any, duration: float, source: str) -> tuple[TimedCommand, ...]:
    if not isinstance(data, list):
        raise ScenarioError(source, "commands", f"expected a list of {{t, command}} entries, got {data!r}")
    out: list[TimedCommand] = []
    for i, entry in enumerate(data):
        key = f"commands[{i}]"
        if not isinstance(entry, Mapping):
            raise ScenarioError(source, key, f"expected a mapping {{t, command}}, got {entry!r}")
        _check_keys(entry, {"t": True, "command": True}, source, f"{key}.")
        t = _number(entry["t"], source, f"{key}.t")
        if t < 0:
            raise ScenarioError(source, f"{key}.t", f"must be >= 0, got {t!r}")
        if t > duration:
            raise ScenarioError(source, f"{key}.t", f"lies after duration_s ({duration}), got {t!r}")
        if out and not t > out[-1].t:
            raise ScenarioError(source, f"{key}.t",
                                f"commands must be sorted by strictly increasing t: {t!r} after {out[-1].t!r}")
        word = entry["command"]
        if not isinstance(word, str) or word.strip().lower() not in COMMAND_WORDS:
            raise ScenarioError(source, f"{key}.command",
                                f"unknown command {word!r}; expected one of: {', '.join(COMMAND_WORDS)}")
        out.append(TimedCommand(t, word.strip().lower()))
    return tuple(out)


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as read from YAML) into a :class:`Scenario`."""
    if not isinstance(data, Mapping):
        raise ScenarioError(source, "<file>", "expected a mapping at the top level")
    _check_keys(data, _TOP_KEYS, source, "")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(source, "name", f"expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(source, "description", f"expected a string, got {description!r}")
    duration = _value("pos", data["duration_s"], source, "duration_s")
    terrain = _terrain(data["terrain"], source)
    commands = _commands(data["commands"], duration, source)
    return Scenario(name=name, duration_s=duration, terrain=terrain, commands=commands,
                    description=description, source=source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; a bare name (``stairs``) means a shipped one."""
    path = Path(path)
    if not path.suffix and not path.exists():
        path = scenario_path(str(path))
    source = str(path)
    if not path.is_file():
        raise ScenarioError(source, "<file>", "no such scenario file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "<file>", f"not valid YAML: {exc}") from None
    return parse_scenario(data, source)


def scenario_dir() -> Path:
    """The shipped scenarios: the repo's config/scenarios or the installed share folder."""
    here = Path(__file__).resolve().parent
    repo = here.parent / "config" / "scenarios"
    if repo.is_dir():
        return repo
    import sys
    return Path(sys.prefix) / "share" / "fcp_gait_ros" / "config" / "scenarios"


def scenario_path(name: str) -> Path:
    """Path of the shipped scenario ``name`` (``flat`` -> .../config/scenarios/flat.yaml)."""
    return scenario_dir() / f"{name}.yaml"


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))
