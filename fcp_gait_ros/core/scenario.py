"""Scenario files (``config/scenarios/*.yaml``): the terrain and the teleop commands of a run.

Schema (docs/simulation.md, "Scenarios")::

    name: stairs              # string, required
    description: ...          # string, optional
    duration_s: 120.0         # > 0, required
    terrain:                  # required
      type: stairs            # flat | stairs | heightfield | box
      ...                     # the keys of that type, below
    commands:                 # required list (may be empty), strictly increasing t
      - {t: 0.0, command: forward}    # forward | left | right | stop
      - {t: 5.0, twist: {linear_x: 0.2, angular_z: 0.1}}   # or a Twist [m/s, rad/s]
    faults:                   # optional list: what fails during the run (docs/graph.md)
      - {t: 10.0, fault: kill, node: L5}                  # kill -9, respawned, rejoins
      - {t: 10.0, fault: kill, node: L5, respawn: false}  # lost for good
      - {t: 12.0, fault: stop, node: R3, duration_s: 3.0} # SIGSTOP, SIGCONT 3 s later
      - {t: 5.0, fault: drop, topic: /fcp/leg_L4/position, duration_s: 0.5}
      - {t: 5.0, fault: delay, topic: /fcp/leg_L4/position, duration_s: 0.5, delay_s: 0.05}

Terrain keys (lengths in m; x is measured from the head trunk's initial centre along
the initial heading, y to its left; "opt" keys have the default shown):

* ``flat``: none.
* ``stairs``: ``start_x_m`` (first riser), ``steps`` (>= 1), ``rise_m``, ``run_m``;
  opt ``width_m`` 4.0, ``top_run_m`` (= run_m; length of the top tread), ``descending``
  false.  Descending, the robot starts on a landing ``steps x rise_m`` high that reaches
  ``start_x_m``, where the first step down is; the last riser is at
  ``start_x_m + (steps - 1) run_m`` and flat ground is beyond it.
* ``heightfield``: ``amplitude_m`` (heights within +-a), ``seed`` (int); opt
  ``start_x_m`` 0.5 (rough ground begins there; flat behind it), ``size_m`` [8.0, 4.0]
  (length and width of the rough patch), ``resolution_m`` 0.05, ``feature_m`` 0.2
  (spacing of the random control points the surface interpolates).
* ``box``: ``size_m`` [x, y, z], ``position_m`` [x, y] (centre of its footprint).

Before the first command (and with an empty list) the robot is commanded ``stop``.

Fault entries (:class:`FaultEntry`; times in sim seconds, turned into ticks by
:mod:`fcp_gait_ros.core.faults`): ``kill`` a node (a leg ``L5``, or ``operator``) --
``respawn`` (default true) restarts it and it rejoins ``rejoin_after_s`` (default 0.5 s)
later, ``respawn: false`` loses it for good; ``stop`` a node for ``duration_s`` (SIGSTOP,
then SIGCONT); ``drop`` or ``delay`` (by ``delay_s``) the messages of one ``topic`` for
``duration_s``.  Every layout injects the same faults at the same ticks.

The models below are that schema (frozen pydantic dataclasses, :mod:`fcp_gait_ros.core.schema`):
a new key is one annotated field, a new terrain one model in ``_TERRAINS``, and a file
that holds a scenario and more (a campaign family with a grid) is a model with a
:class:`Scenario` field or a subclass of it, validated with
:func:`fcp_gait_ros.core.schema.validate`.  Every error is a :class:`ScenarioError`
naming the file and the key (an unknown key with the nearest known one).  Pure module:
no rclpy, no pybullet.
"""
# No "from __future__ import annotations": pydantic reads these annotations at class creation.
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AfterValidator, Field, model_validator
from pydantic.dataclasses import dataclass

from fcp_gait_ros.core.allocation import COMMAND_WORDS
from fcp_gait_ros.core.errors import ScenarioError
from fcp_gait_ros.core.messages import Command
from fcp_gait_ros.core.operator_logic import TwistInput, twist_text
from fcp_gait_ros.core.schema import (
    SCHEMA,
    Flag,
    Integer,
    KeyedError,
    NonNegative,
    Number,
    Positive,
    Text,
    validate,
    vector,
)

__all__ = ["ScenarioError", "FlatTerrain", "StairsTerrain", "HeightfieldTerrain", "BoxTerrain",
           "Terrain", "TimedTwist", "TimedCommand", "FaultEntry", "FAULT_KINDS", "FAULT_NODES", "Scenario",
           "TERRAIN_TYPES", "load_scenario", "parse_scenario", "scenario_dir", "scenario_path", "list_scenarios"]


@dataclass(frozen=True, config=SCHEMA)
class FlatTerrain:
    type: Literal["flat"] = "flat"


@dataclass(frozen=True, config=SCHEMA)
class StairsTerrain:
    start_x_m: NonNegative
    steps: Annotated[Integer, Field(ge=1)]
    rise_m: Positive
    run_m: Positive
    width_m: Positive = 4.0
    top_run_m: Positive | None = None       # None: run_m
    descending: Flag = False                # True: the robot starts on the top and walks down
    type: Literal["stairs"] = "stairs"

    @property
    def top_run(self) -> float:
        return self.run_m if self.top_run_m is None else self.top_run_m

    @property
    def top_height_m(self) -> float:
        return self.steps * self.rise_m

    @property
    def bottom_x_m(self) -> float:
        """Descending: x of the last riser, where the flat ground below begins."""
        return self.start_x_m + (self.steps - 1) * self.run_m


@dataclass(frozen=True, config=SCHEMA)
class HeightfieldTerrain:
    amplitude_m: NonNegative
    seed: Integer
    start_x_m: NonNegative = 0.5
    size_m: vector(2, Positive) = (8.0, 4.0)
    resolution_m: Positive = 0.05
    feature_m: Positive = 0.2
    type: Literal["heightfield"] = "heightfield"

    @model_validator(mode="after")
    def _check(self) -> "HeightfieldTerrain":
        if self.resolution_m > min(self.size_m) / 2:
            raise KeyedError("resolution_m", "must be at most half of the patch size")
        if self.feature_m < self.resolution_m:
            raise KeyedError("feature_m", "must be >= terrain.resolution_m")
        return self


@dataclass(frozen=True, config=SCHEMA)
class BoxTerrain:
    size_m: vector(3, Positive)
    position_m: vector(2)
    type: Literal["box"] = "box"


# One model per value of ``type``; a new terrain is a model above and one entry here.
_TERRAINS = (FlatTerrain, StairsTerrain, HeightfieldTerrain, BoxTerrain)
Terrain = Annotated[FlatTerrain | StairsTerrain | HeightfieldTerrain | BoxTerrain, Field(discriminator="type")]
TERRAIN_TYPES = tuple(cls.type for cls in _TERRAINS)


def _command_word(word: str) -> str:
    word = word.strip().lower()
    if word not in COMMAND_WORDS:
        raise ValueError(f"unknown command {word!r}; expected one of: {', '.join(COMMAND_WORDS)}")
    return word


def _non_empty(text: str) -> str:
    if not text.strip():
        raise ValueError(f"expected a non-empty string, got {text!r}")
    return text


@dataclass(frozen=True, config=SCHEMA)
class TimedTwist:
    """A Twist of a scenario's schedule (teleop_twist_keyboard's convention)."""
    linear_x: Number = 0.0                                  # [m/s] forward speed
    angular_z: Number = 0.0                                 # [rad/s] turn rate, > 0 left


@dataclass(frozen=True, config=SCHEMA)
class TimedCommand:
    t: NonNegative                                          # sim time [s] from which the command holds
    command: Annotated[Text, AfterValidator(_command_word)] | None = None   # forward | left | right | stop
    twist: TimedTwist | None = None                         # or a Twist (exactly one of the two)

    @model_validator(mode="after")
    def _one(self) -> "TimedCommand":
        if (self.command is None) == (self.twist is None):
            raise KeyedError("command", "give exactly one of command (a word) and twist")
        return self

    @property
    def value(self) -> Command | TwistInput:
        """What the operator is given: a Command, or a TwistInput."""
        if self.twist is not None:
            return TwistInput(self.twist.linear_x, self.twist.angular_z)
        return COMMAND_WORDS[self.command]

    @property
    def label(self) -> str:
        """The word, or ``twist:LINEAR_X,ANGULAR_Z`` (what the launcher sends, and the
        phase's name in a run summary)."""
        return self.command if self.twist is None else twist_text(self.value)


#: The kinds of fault entry: node faults (kill, stop) and topic faults (drop, delay).
FAULT_KINDS = ("kill", "stop", "drop", "delay")
#: Nodes a fault entry may name besides the legs (L1 .. R<N>).
FAULT_NODES = ("operator", "recorder")
#: Default of ``rejoin_after_s``: how long a killed, respawned node stays out [sim s].
REJOIN_AFTER_S = 0.5


def _fault_node(text: str) -> str:
    text = text.strip()
    if text in FAULT_NODES:
        return text
    name = text[4:] if text.startswith("leg_") else text
    if len(name) < 2 or name[0] not in ("L", "R") or not name[1:].isdigit() or int(name[1:]) < 1:
        raise ValueError(f"expected a leg (L1 .. R<N>) or one of {', '.join(FAULT_NODES)}; got {text!r}")
    return name


@dataclass(frozen=True, config=SCHEMA)
class FaultEntry:
    """One fault of a run (the module docstring lists the kinds).  The leg names are
    checked against robot.segments when the run's plan is made (core/faults.py)."""
    t: NonNegative                                            # sim time [s] it happens
    fault: Literal["kill", "stop", "drop", "delay"]
    node: Annotated[Text, AfterValidator(_fault_node)] | None = None   # kill, stop
    topic: Text | None = None                                 # drop, delay
    respawn: Flag | None = None                               # kill: restarted and rejoins (default true)
    rejoin_after_s: Positive | None = None                    # kill + respawn (default 0.5)
    duration_s: Positive | None = None                        # stop, drop, delay
    delay_s: Positive | None = None                           # delay

    @model_validator(mode="after")
    def _check(self) -> "FaultEntry":
        node_fault = self.fault in ("kill", "stop")
        respawns = self.respawns
        if node_fault and self.node is None:
            raise KeyedError("node", f"missing key (a {self.fault} fault names its node)")
        if not node_fault and self.topic is None:
            raise KeyedError("topic", f"missing key (a {self.fault} fault names its topic)")
        for key, allowed in (("node", node_fault), ("topic", not node_fault),
                             ("respawn", self.fault == "kill"),
                             ("rejoin_after_s", self.fault == "kill" and respawns),
                             ("duration_s", self.fault != "kill"), ("delay_s", self.fault == "delay")):
            if getattr(self, key) is not None and not allowed:
                raise KeyedError(key, f"does not apply to this fault ({self.fault}"
                                      f"{', respawn: false' if self.fault == 'kill' and not respawns else ''})")
        if self.fault == "kill" and self.node == "recorder" and not respawns:
            raise KeyedError("respawn", "the recorder is always respawned (into a new bag)")
        if self.fault != "kill" and self.duration_s is None:
            raise KeyedError("duration_s", f"missing key (how long the {self.fault} lasts)")
        if self.fault == "delay" and self.delay_s is None:
            raise KeyedError("delay_s", "missing key (by how much the messages are late)")
        if self.fault == "stop" and self.node == "recorder":
            raise KeyedError("node", "stop applies to a leg or the operator")
        return self

    @property
    def respawns(self) -> bool:
        """kill: whether the node is restarted (``respawn``, default true)."""
        return self.respawn is not False

    @property
    def rejoin_after(self) -> float:
        """kill + respawn: how long the node is out [sim s]."""
        return REJOIN_AFTER_S if self.rejoin_after_s is None else self.rejoin_after_s


@dataclass(frozen=True, config=SCHEMA)
class Scenario:
    name: Annotated[Text, AfterValidator(_non_empty)]
    duration_s: Positive
    terrain: Terrain
    commands: tuple[TimedCommand, ...]
    description: Text = ""
    faults: tuple[FaultEntry, ...] = ()
    source: Annotated[Text, Field(exclude=True)] = "<scenario>"   # the file it was read from; not a key of the file

    def command_at(self, t: float) -> str:
        """The command word in force at sim time t (``stop`` before the first one)."""
        word = "stop"
        for c in self.commands:
            if c.t <= t + 1e-9:
                word = c.label
            else:
                break
        return word

    @model_validator(mode="after")
    def _check(self) -> "Scenario":
        for i, c in enumerate(self.commands):
            if c.t > self.duration_s:
                raise KeyedError(f"commands[{i}].t", f"lies after duration_s ({self.duration_s}), got {c.t!r}")
            if i and not c.t > self.commands[i - 1].t:
                raise KeyedError(f"commands[{i}].t", "commands must be sorted by strictly increasing t: "
                                                     f"{c.t!r} after {self.commands[i - 1].t!r}")
        for i, f in enumerate(self.faults):
            if f.t > self.duration_s:
                raise KeyedError(f"faults[{i}].t", f"lies after duration_s ({self.duration_s}), got {f.t!r}")
        return self


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as read from YAML) into a :class:`Scenario`."""
    if not isinstance(data, Mapping):
        raise ScenarioError(source, "<file>", "expected a mapping at the top level")
    if "source" in data:
        raise ScenarioError(source, "source", "unknown key (the file's path is the source)")
    return validate(Scenario, {**data, "source": source}, source, ScenarioError)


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
    repo = here.parent.parent / "config" / "scenarios"
    if repo.is_dir():
        return repo
    return Path(sys.prefix) / "share" / "fcp_gait_ros" / "config" / "scenarios"


def scenario_path(name: str) -> Path:
    """Path of the shipped scenario ``name`` (``flat`` -> .../config/scenarios/flat.yaml)."""
    return scenario_dir() / f"{name}.yaml"


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))
