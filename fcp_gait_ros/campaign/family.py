"""Family files (``config/families/*.yaml``): a base scenario, a grid of variations,
perturbed repeats per cell and the success criteria of one campaign.

Schema (docs/campaigns.md)::

    name: stairs                     # required
    description: ...                 # optional
    base: stairs                     # a shipped scenario name, or an inline scenario mapping
    duration_s: 120                  # optional: the run length (default: the scenario's)
    params: {gait.kp: 300}           # optional fixed overrides (config keys, or scenario keys)
    grid:                            # optional: dotted key -> values of the cells
      terrain.rise_m: [0.15, 0.2]
      gait.kp: {range: [200, 401, 100]}        # Python's range: stop excluded
    ensemble:                        # optional: keys whose values are pooled into every cell
      terrain.seed: {range: [1, 6]}
    repeats: 5                       # perturbed repeats per cell (and ensemble value)
    seed_offset: 0                   # repeat r runs with sim.perturbation.seed = seed_offset + r
    layout: direct                   # direct (default), single-process or processes (fcp-launch as a child)
    compare_direct: false            # ROS layouts: also run each spec in direct, record both shas
    record: false                    # ROS layouts: each run records RUN_DIR/run.mcap (--record)
    success:                         # every criterion given must hold
      not_fallen: true
      all_on_top: true               # ascending stairs: every trunk on the top tread
      all_past: false                # box, descending stairs: every trunk past the goal line
      end_when_met: false            # end a run as soon as all_on_top / all_past holds
      forward_m_min: 1.0
      abs_heading_change_deg_max: 30
      abs_lateral_m_max: 1.0
      phases: [{index: 1, heading_change_deg_min: 20}]
      equal_to_direct: true          # compare_direct: the trajectory equals the direct layout's
      rejoin_wall_s_max: 2.0         # ROS layouts: every killed leg back within this wall time
      bag_lost_s_max: 1.0            # record: a killed recorder's bag lost at most this much sim time
      commands:                      # per phase of a kind, in every cell (steering)
        - {command: forward, after: turn, abs_heading_change_deg_max: 15, heading_error_late_deg_max: 5}
        - {command: left, min_duration_s: 20, turn_ratio_min: 0.75, turn_ratio_max: 1.25}
        - {command: stop, stop_travel_m_max: 0.3, stop_turn_deg_max: 5, stop_rest_after_s_max: 3}
    metrics: [forward_m, heading_change_deg]   # summary values aggregated per cell
    capability:                      # optional: the capability figure (success rate against axis)
      axis: terrain.rise_m           # a grid key with numeric values
      label: step height [m]         # optional: the axis' name on the figure
      series: terrain.run_m          # optional: one line per value of this grid or ensemble key
      series_label: tread [m]        # optional: the legend's title

Keys that start with ``terrain.``, ``commands`` or ``faults`` (``terrain.size_m[2]``,
``commands[1].command``, ``faults`` as a whole list) and ``duration_s`` vary the scenario; every other key is a
config parameter (``fcp_gait_ros.core.config``).  :func:`load_family` validates the
file and then every cell's scenario and configuration before anything runs; every error
is a :class:`FamilyError` naming the file and the key (with the nearest valid key for a
misspelling).  Imports no pybullet or rclpy (the config check of a cell's segment count
lives in :mod:`fcp_gait_ros.campaign.plan`).
"""
from __future__ import annotations

import difflib
import math
import re
import sys
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from fcp_gait_ros.core.scenario import list_scenarios

__all__ = ["FamilyError", "Family", "Success", "PhaseCriterion", "CommandCriterion", "Capability", "PHASE_VALUES",
           "LIST_VALUES", "LIST_METRIC", "LAYOUTS",
           "load_family", "parse_family",
           "family_dir", "family_path", "list_families", "expand_values", "is_scenario_key",
           "METRICS", "PHASE_METRIC", "check_metric", "DEFAULT_METRICS"]


class FamilyError(ValueError):
    """A family file is malformed: the message names the file and the key."""

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


#: Numeric values of a run summary (fcp_gait_ros.sim.run.SimulationRun.summary) that a
#: family may aggregate; ``phases[i].forward_m`` / ``phases[i].heading_change_deg`` too, and
#: the values of the summary's fault reports (LIST_METRIC: ``faults[0].wall_out_s``,
#: ``restarts[0].announced_after_s``, ``recovered_bags[0].lost_s``; docs/graph.md).
METRICS = ("forward_m", "lateral_m", "heading_change_deg", "sim_time_s", "wall_time_s", "rtf",
           "trunk_contact_s", "trunk_leaning_s", "segments_on_top", "segments_on_top_end", "all_on_top_at_s",
           "segments_past", "all_past_at_s", "ended_early_at_s",
           "relay_error_m.median", "relay_error_m.p95", "relay_error_m.max",
           "coupled_swing_violations", "pair_swing_ticks", "adjacent_swing_ticks",
           "steps_per_leg.min", "steps_per_leg.max", "ik_clamped_commands",
           "deadline_misses", "rejoin_wait_s", "schedule_slips")
#: the values of a phase (core/metrics.py, Phase) a criterion or a metric may name
PHASE_VALUES = ("forward_m", "heading_change_deg", "heading_ref_change_deg", "heading_error_rms_deg",
                "heading_error_max_deg", "heading_error_late_max_deg", "heading_error_end_deg",
                "turn_rate_deg_s", "turn_ratio", "speed_mps", "head_speed_mps", "speed_command_mps", "speed_ratio",
                "overshoot_deg", "settling_time_s", "stop_travel_m", "stop_turn_deg", "stop_rest_after_s")
PHASE_METRIC = re.compile(r"^phases\[(\d+)\]\.(" + "|".join(PHASE_VALUES) + r")$")
#: the numeric values of the summary's fault reports a metric may name, per list
LIST_VALUES = {
    "faults": ("tick_failed", "tick_rejoined", "t_failed_s", "t_rejoined_s", "missed_ticks",
               "commands_held", "wall_out_s"),
    "restarts": ("tick", "wall", "announced_after_s"),
    "recovered_bags": ("messages", "chunks", "killed_at_s", "last_message_s", "lost_s"),
}
LIST_METRIC = re.compile(r"^(" + "|".join(LIST_VALUES) + r")\[(\d+)\]\.(\w+)$")
#: the layouts a campaign runs in (docs/campaigns.md); the ROS ones through fcp-launch
LAYOUTS = ("direct", "single-process", "processes")
DEFAULT_METRICS = ("forward_m", "lateral_m", "heading_change_deg")


def check_metric(name: str) -> str | None:
    """None if ``name`` is a metric; else the message (with the nearest metric)."""
    if name in METRICS or PHASE_METRIC.match(name):
        return None
    m = LIST_METRIC.match(name)
    if m and m.group(3) in LIST_VALUES[m.group(1)]:
        return None
    if m:
        return f"unknown metric {name!r}: a {m.group(1)}[i] entry has {', '.join(LIST_VALUES[m.group(1)])}"
    hint = difflib.get_close_matches(name, METRICS, n=1, cutoff=0.6)
    return (f"unknown metric {name!r}" + (f" (did you mean '{hint[0]}'?)" if hint else
            f"; known: {', '.join(METRICS)}, phases[i].<{'|'.join(PHASE_VALUES)}>"))


def is_scenario_key(key: str) -> bool:
    """Keys that vary the scenario (the rest are config parameters)."""
    return (key == "duration_s" or key == "terrain" or key.startswith("terrain.")
            or key.startswith("terrain[") or key == "commands" or key.startswith("commands[")
            or key.startswith("commands.") or key == "faults" or key.startswith("faults["))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False)


class _PhaseBounds(_Strict):
    """Bounds on the values of one command phase (core/metrics.py): each given must hold."""
    forward_m_min: float | None = None
    forward_m_max: float | None = None
    heading_change_deg_min: float | None = None
    heading_change_deg_max: float | None = None
    abs_heading_change_deg_max: float | None = Field(default=None, ge=0)
    heading_error_late_deg_max: float | None = Field(default=None, ge=0)   # |heading - psi*| from 5 s on
    heading_error_rms_deg_max: float | None = Field(default=None, ge=0)
    turn_ratio_min: float | None = None           # heading change / psi*'s change
    turn_ratio_max: float | None = None
    speed_ratio_min: float | None = None          # the head's speed / the commanded speed
    speed_ratio_max: float | None = None
    stop_travel_m_max: float | None = Field(default=None, ge=0)        # any trunk, from the stop on
    stop_turn_deg_max: float | None = Field(default=None, ge=0)
    stop_rest_after_s_max: float | None = Field(default=None, ge=0)    # every trunk below 0.02 m/s


class PhaseCriterion(_PhaseBounds):
    """Bounds on one command phase of the run (``summary.phases[index]``)."""
    index: int = Field(ge=0)


class CommandCriterion(_PhaseBounds):
    """Bounds on every phase of one kind that lasts at least ``min_duration_s``, in every
    cell of the family.  ``command``: a word, ``twist`` (a timed Twist), ``twist_turn`` /
    ``twist_straight`` (one with / without a turn rate) or ``turn`` (left, right or a
    turning Twist); ``after``: the kind of the phase before it."""
    command: Literal["forward", "left", "right", "stop", "twist", "turn", "twist_turn", "twist_straight"]
    after: Literal["forward", "left", "right", "stop", "twist", "turn", "twist_turn", "twist_straight"] | None = None
    min_duration_s: float = Field(default=0.0, ge=0)


class Success(_Strict):
    """The success criteria of a run; every criterion given must hold."""
    not_fallen: bool = True
    all_on_top: bool = False          # ascending stairs: every trunk on the top tread
    all_past: bool = False            # box, descending stairs: every trunk beyond the goal line
    end_when_met: bool = False        # end the run once all_on_top / all_past holds
    forward_m_min: float | None = None
    abs_heading_change_deg_max: float | None = Field(default=None, ge=0)
    abs_lateral_m_max: float | None = Field(default=None, ge=0)
    phases: list[PhaseCriterion] = []
    commands: list[CommandCriterion] = []
    #: compare_direct: the run's trajectory_sha256 equals the direct layout's for the same spec
    equal_to_direct: bool = False
    #: ROS layouts: every planned kill of a leg back in the lockstep within this many wall
    #: seconds (the summary's faults[].wall_out_s: its first tick out -> its command of the
    #: rejoin tick); a killed leg that never came back misses it
    rejoin_wall_s_max: float | None = Field(default=None, gt=0)
    #: record: every bag a killed recorder left lost at most this many seconds of sim time
    #: (the summary's recovered_bags[].lost_s); a cut bag that could not be recovered misses it
    bag_lost_s_max: float | None = Field(default=None, ge=0)


class Capability(_Strict):
    """The capability axis of a family: success rate against ``axis``, a grid key with
    numeric values.  The runs of every cell with the same axis value are pooled (over the
    other grid keys, the ensemble and the repeats) into one point; with ``series`` (another
    grid key, or an ensemble key) one line per value of it."""
    axis: str = Field(min_length=1)
    label: str | None = None          # the x axis' name (default: the key)
    series: str | None = Field(default=None, min_length=1)
    series_label: str | None = None   # the legend's title (default: the key)


class Family(_Strict):
    """A validated family file (the grid's values already expanded to lists)."""
    name: str = Field(min_length=1)
    description: str = ""
    base: str | dict[str, Any]
    duration_s: float | None = Field(default=None, gt=0)
    params: dict[str, Any] = {}
    grid: dict[str, Any] = {}
    ensemble: dict[str, Any] = {}
    repeats: int = Field(default=1, ge=1)
    seed_offset: int = Field(default=0, ge=0)
    layout: Literal["direct", "single-process", "processes"] = "direct"
    compare_direct: bool = False
    record: bool = False
    success: Success = Success()
    metrics: list[str] = list(DEFAULT_METRICS)
    capability: Capability | None = None
    source: str = Field(default="<family>", exclude=True)

    @field_validator("params", mode="before")
    @classmethod
    def _flatten_params(cls, value: Any) -> Any:
        return _flatten(value) if isinstance(value, dict) else value

    @field_validator("metrics")
    @classmethod
    def _known_metrics(cls, value: list[str]) -> list[str]:
        for name in value:
            message = check_metric(name)
            if message:
                raise ValueError(message)
        return value

    @property
    def varied(self) -> list[str]:
        """The grid's keys in file order (the figure's x axis first)."""
        return list(self.grid)


def _flatten(nested: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def expand_values(value: Any, source: str, key: str) -> list[Any]:
    """A grid entry: a non-empty list of values, or ``{range: [start, stop(, step)]}``
    (Python's range, stop excluded; floats allowed, rounded to 12 digits)."""
    if isinstance(value, list):
        if not value:
            raise FamilyError(source, key, "expected a non-empty list of values")
        return list(value)
    if isinstance(value, dict):
        if set(value) != {"range"}:
            extra = sorted(set(value) - {"range"})
            hint = difflib.get_close_matches(str(extra[0]), ["range"], n=1, cutoff=0.6) if extra else []
            raise FamilyError(source, f"{key}.{extra[0]}" if extra else f"{key}.range",
                              ("unknown key" + (" (did you mean 'range'?)" if hint else "")) if extra
                              else "missing key")
        spec = value["range"]
        if (not isinstance(spec, list) or len(spec) not in (2, 3)
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in spec)):
            raise FamilyError(source, f"{key}.range", f"expected [start, stop] or [start, stop, step] numbers, got {spec!r}")
        start, stop = spec[0], spec[1]
        step = spec[2] if len(spec) == 3 else 1
        if not all(math.isfinite(v) for v in spec) or step == 0:
            raise FamilyError(source, f"{key}.range", f"needs finite numbers and a non-zero step, got {spec!r}")
        if all(isinstance(v, int) for v in (start, stop, step)):
            values = list(range(start, stop, step))
        else:
            count = math.ceil((stop - start) / step - 1e-9)
            values = [round(start + i * step, 12) for i in range(max(0, count))]
        if not values:
            raise FamilyError(source, f"{key}.range", f"{spec!r} is empty")
        return values
    raise FamilyError(source, key, f"expected a list of values or {{range: [start, stop, step]}}, got {value!r}")


def _loc_key(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<file>"


def _fields_at(loc: tuple) -> list[str]:
    """The keys a mapping at ``loc`` may have (for the nearest-key hint)."""
    model: Any = Family
    for part in loc:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part) if hasattr(model, "model_fields") else None
        if field is None:
            return []
        ann = field.annotation
        inner = getattr(ann, "__args__", None)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        elif inner and isinstance(inner[0], type) and issubclass(inner[0], BaseModel):
            model = inner[0]
        else:
            return []
    return [k for k in model.model_fields if k != "source"]


def _family_error(exc: ValidationError, source: str) -> FamilyError:
    err = exc.errors()[0]
    loc = tuple(err["loc"])
    key = _loc_key(loc)
    if err["type"] == "extra_forbidden":
        allowed = _fields_at(loc[:-1])
        hint = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
        prefix = _loc_key(loc[:-1]) + "." if loc[:-1] else ""
        return FamilyError(source, key, "unknown key" + (f" (did you mean '{prefix}{hint[0]}'?)" if hint
                                                         else f"; known keys: {', '.join(allowed)}"))
    if err["type"] == "missing":
        return FamilyError(source, key, "missing key")
    message = err["msg"].removeprefix("Value error, ")
    return FamilyError(source, key, f"{message}, got {err.get('input')!r}")


def parse_family(data: Any, source: str = "<family>") -> Family:
    """Validate a family mapping (as read from YAML) into a :class:`Family` whose grid and
    ensemble hold lists.  Checks the file's own schema only; :func:`fcp_gait_ros.campaign.plan.plan_family`
    checks every cell against the scenario and config schemas."""
    if not isinstance(data, dict):
        raise FamilyError(source, "<file>", "expected a mapping at the top level")
    if "source" in data:
        raise FamilyError(source, "source", "unknown key")
    try:
        family = Family(**data, source=source)
    except ValidationError as exc:
        raise _family_error(exc, source) from None
    if isinstance(family.base, str) and family.base not in list_scenarios() and not Path(family.base).suffix:
        hint = difflib.get_close_matches(family.base, list_scenarios(), n=1, cutoff=0.6)
        raise FamilyError(source, "base", f"no shipped scenario {family.base!r}"
                          + (f" (did you mean '{hint[0]}'?)" if hint else f"; shipped: {', '.join(list_scenarios())}"))
    grid = {k: expand_values(v, source, f"grid.{k}") for k, v in family.grid.items()}
    ensemble = {k: expand_values(v, source, f"ensemble.{k}") for k, v in family.ensemble.items()}
    for section, keys in (("grid", grid), ("ensemble", ensemble)):
        for k in keys:
            if not isinstance(k, str) or not k:
                raise FamilyError(source, f"{section}.{k}", "keys must be non-empty dotted names")
            if k in family.params:
                raise FamilyError(source, f"{section}.{k}", "is also fixed in params; give it in one place")
    for k in set(grid) & set(ensemble):
        raise FamilyError(source, f"ensemble.{k}", "is also a grid key; give it in one place")
    if family.capability is not None:
        _check_capability(family.capability, grid, ensemble, source)
    return family.model_copy(update={"grid": grid, "ensemble": ensemble})


def with_params(family: Family, params: dict[str, Any]) -> Family:
    """``family`` with ``params`` (flat config or scenario keys, e.g. from ``--param``)
    laid over its ``params`` -- a variant of the family, for an A/B of a setting over
    the same cells and seeds.  A key the family varies (grid, ensemble) is an error: the
    variant would not be the family any more."""
    for k in params:
        for section, keys in (("grid", family.grid), ("ensemble", family.ensemble)):
            if k in keys:
                raise FamilyError(family.source, f"{section}.{k}",
                                  f"--param {k}: the family varies it; keep its cells with --cell instead")
    return family.model_copy(update={"params": {**family.params, **params}})


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_capability(cap: Capability, grid: dict[str, list], ensemble: dict[str, list], source: str) -> None:
    """The axis is a grid key with numeric values; the series another grid key or an ensemble key."""
    known = f"grid: {', '.join(grid) or 'none'}"
    if cap.axis not in grid:
        hint = difflib.get_close_matches(cap.axis, list(grid), n=1, cutoff=0.6)
        why = (" (an ensemble key: its values are pooled into every point, not an axis)"
               if cap.axis in ensemble else f" (did you mean '{hint[0]}'?)" if hint else f"; {known}")
        raise FamilyError(source, "capability.axis", f"{cap.axis!r} is not a grid key{why}")
    bad = [v for v in grid[cap.axis] if not _is_number(v)]
    if bad:
        raise FamilyError(source, "capability.axis",
                          f"grid.{cap.axis} has values that are not numbers ({bad[0]!r}); the capability "
                          "axis needs numeric values")
    if cap.series is not None:
        if cap.series == cap.axis:
            raise FamilyError(source, "capability.series", f"{cap.series!r} is the axis itself")
        if cap.series not in grid and cap.series not in ensemble:
            keys = [*grid, *ensemble]
            hint = difflib.get_close_matches(cap.series, keys, n=1, cutoff=0.6)
            raise FamilyError(source, "capability.series",
                              f"{cap.series!r} is neither a grid nor an ensemble key"
                              + (f" (did you mean '{hint[0]}'?)" if hint
                                 else f"; {known}; ensemble: {', '.join(ensemble) or 'none'}"))


def load_family(path: str | Path) -> Family:
    """Read a family file and validate its schema; a bare name means a shipped family."""
    path = Path(path)
    if not path.suffix and not path.exists():
        path = family_path(str(path))
    source = str(path)
    if not path.is_file():
        raise FamilyError(source, "<file>", "no such family file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise FamilyError(source, "<file>", f"not valid YAML: {_yaml_problem(exc)}") from None
    family = parse_family(data, source)
    if isinstance(family.base, str) and Path(family.base).suffix:
        base = Path(family.base)
        if not base.is_absolute():
            base = path.parent / base
        family = family.model_copy(update={"base": str(base)})
    return family


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML error in one line: where and what."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" if mark is not None else problem


def family_dir() -> Path:
    """The shipped families: the repo's config/families or the installed share folder."""
    repo = Path(__file__).resolve().parent.parent.parent / "config" / "families"
    if repo.is_dir():
        return repo
    return Path(sys.prefix) / "share" / "fcp_gait_ros" / "config" / "families"


def family_path(name: str) -> Path:
    return family_dir() / f"{name}.yaml"


def list_families() -> list[str]:
    return sorted(p.stem for p in family_dir().glob("*.yaml"))
