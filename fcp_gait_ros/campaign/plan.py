"""A campaign's plan: every (cell, repeat) of a family as a run specification, each
validated against the scenario and config schemas before anything runs.

A cell is one combination of the grid's values.  Its runs are the product of the
ensemble's values (pooled into the cell) and the perturbed repeats: repeat r runs with
``sim.perturbation.seed = seed_offset + r`` (r = 1..repeats; seed 0 is the unperturbed
run and no campaign runs it).  Each run is identified by ``run_id``, a hash of what
determines its trajectory (the scenario mapping, the config overrides with the seed,
the number of ticks; and the layout and the recording of a ROS-layout run), so a results
file written for another version of the family never passes for this one.

The layout (the family's ``layout``, or ``fcp-campaign --layout``) is part of the plan: a
ROS layout runs each spec through ``fcp-launch`` (fcp_gait_ros.campaign.launcher), and
what such a run can be asked is checked here too (kill and stop faults need
``processes``; a recorder fault needs ``record: true``; the criteria on wall times,
bags and the direct comparison need what they measure).
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fcp_gait_ros.campaign.family import LAYOUTS, Family, FamilyError, is_scenario_key
from fcp_gait_ros.core.config import ConfigError, load_config
from fcp_gait_ros.core.options import ticks_for
from fcp_gait_ros.core.scenario import ScenarioError, StairsTerrain, load_scenario, parse_scenario, scenario_path
from fcp_gait_ros.sim.model import check_segments
from fcp_gait_ros.sim.terrain import goal_x

__all__ = ["SEED_KEY", "RunSpec", "Cell", "Plan", "plan_family", "cell_label", "set_path"]

#: The config key of the perturbation (0: the unperturbed run; S > 0 perturbs the initial
#: pose and joint angles reproducibly).  The campaign owns it: a family may not set it.
SEED_KEY = "sim.perturbation.seed"


@dataclass(frozen=True)
class RunSpec:
    """One run: what a worker needs (JSON-able, see :meth:`as_dict`) and where it belongs."""
    run_id: str
    cell: dict            # the grid's values of its cell
    ensemble: dict        # the ensemble's values of this run
    seed: int             # sim.perturbation.seed
    scenario: dict        # the scenario mapping (parse_scenario's input)
    scenario_source: str
    overrides: dict       # dotted config overrides, the seed included
    ticks: int
    layout: str = "direct"          # direct, single-process or processes
    record: bool = False            # ROS layouts: the run records a bag
    compare_direct: bool = False    # ROS layouts: the same spec also runs in direct
    until: str | None = None        # "all_on_top" / "all_past": end the run once it holds

    def as_dict(self) -> dict:
        return {"run_id": self.run_id, "cell": self.cell, "ensemble": self.ensemble, "seed": self.seed,
                "scenario": self.scenario, "scenario_source": self.scenario_source,
                "overrides": self.overrides, "ticks": self.ticks, "layout": self.layout,
                "record": self.record, "compare_direct": self.compare_direct, "until": self.until}


@dataclass
class Cell:
    values: dict
    label: str
    runs: list[RunSpec] = field(default_factory=list)


@dataclass
class Plan:
    family: Family
    cells: list[Cell]
    duration_s: float            # of the base (a grid may vary it; see the cells' runs)
    seed_key: str = SEED_KEY
    control_dt_s: float = 0.01   # sim.control_dt_s of the runs (of the first cell)
    layout: str = "direct"       # the layout every run of the plan runs in
    compare_direct: bool = False

    @property
    def runs(self) -> list[RunSpec]:
        return [r for c in self.cells for r in c.runs]

    def sim_seconds(self, runs: Iterable[RunSpec] | None = None) -> float:
        """Simulated seconds of ``runs`` (default: every run of the plan)."""
        return round(sum(r.ticks for r in (self.runs if runs is None else runs)) * self.control_dt_s, 6)


def cell_label(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={_text(v)}" for k, v in values.items()) or "base"


def _text(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (list, dict)) else str(value)


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _tokens(key: str) -> list[Any]:
    out, pos = [], 0
    while pos < len(key):
        if key[pos] == "." and out:
            pos += 1
        m = _TOKEN.match(key, pos)
        if not m:
            raise ValueError(f"cannot read the key {key!r} at {key[pos:]!r}")
        out.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return out


def set_path(mapping: dict, key: str, value: Any) -> None:
    """Set ``terrain.size_m[2]`` / ``commands[1].command`` in a scenario mapping (in place)."""
    parts = _tokens(key)
    node: Any = mapping
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise ValueError(f"{key}: index [{part}] is not in the base scenario")
            node = node[part]
        else:
            if not isinstance(node, dict):
                raise ValueError(f"{key}: {part!r} is not a mapping in the base scenario")
            if part not in node:
                if isinstance(nxt, int):
                    raise ValueError(f"{key}: {part!r} is not in the base scenario; set it whole")
                node[part] = {}
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{key}: index [{last}] is not in the base scenario")
        node[last] = copy.deepcopy(value)
    else:
        if not isinstance(node, dict):
            raise ValueError(f"{key}: the base scenario has no mapping there")
        node[last] = copy.deepcopy(value)


def _base_mapping(family: Family) -> tuple[dict, str]:
    """The base scenario as a mapping (validated) and the name of its source."""
    source = family.source
    if isinstance(family.base, dict):
        try:
            parse_scenario(family.base, f"{source}: base")
        except ScenarioError as exc:
            raise FamilyError(source, f"base.{exc.key}", _message(exc)) from None
        return copy.deepcopy(family.base), f"{source}: base"
    path = Path(family.base) if Path(family.base).suffix else scenario_path(family.base)
    try:
        load_scenario(path)
    except ScenarioError as exc:
        raise FamilyError(source, "base", str(exc)) from None
    return yaml.safe_load(path.read_text()), str(path)


def _message(exc: ConfigError | ScenarioError) -> str:
    """The message of a ConfigError / ScenarioError without its "source: key: " prefix."""
    if isinstance(getattr(exc, "message", None), str):
        return exc.message
    text, prefix = str(exc), f"{exc.source}: {exc.key}: "
    return text[len(prefix):] if text.startswith(prefix) else text


def _run_id(scenario: Mapping, overrides: Mapping, ticks: int, layout: str = "direct", record: bool = False,
            until: str | None = None) -> str:
    """What determines a run; a direct run's id is what it was before campaigns had layouts."""
    what: dict[str, Any] = {"scenario": scenario, "overrides": overrides, "ticks": ticks}
    if layout != "direct":
        what["layout"] = layout
    if record:
        what["record"] = True
    if until is not None:                # a run that may end early is another run
        what["until"] = until
    blob = json.dumps(what, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _until(success) -> str | None:
    """The terrain criterion a run ends on (``success.end_when_met``), or None."""
    if not success.end_when_met:
        return None
    return "all_on_top" if success.all_on_top else "all_past"


def _section(key: str, family: Family) -> str:
    if key in family.grid:
        return "grid"
    if key in family.ensemble:
        return "ensemble"
    return "params"


def plan_family(family: Family, *, repeats: int | None = None, duration_s: float | None = None,
                only: Mapping[str, Sequence[Any]] | None = None, seed_key: str | None = None,
                layout: str | None = None, compare_direct: bool | None = None) -> Plan:
    """Every run of ``family`` (``repeats`` / ``duration_s`` replace the file's; ``only``
    maps a grid or ensemble key to the values to keep -- a cell or ensemble member is kept
    when its value of every such key is one of them; ``seed_key``: the perturbation's config key,
    default :data:`SEED_KEY`; ``layout`` / ``compare_direct``: replace the file's), each cell's
    scenario and configuration validated.  FamilyError on anything that would not run."""
    source = family.source
    layout = family.layout if layout is None else layout
    compare = family.compare_direct if compare_direct is None else bool(compare_direct)
    _check_layout(family, layout, compare)
    seed_key = SEED_KEY if seed_key is None else seed_key
    repeats = family.repeats if repeats is None else int(repeats)
    if repeats < 1:
        raise FamilyError(source, "repeats", f"must be >= 1, got {repeats}")
    for section, keys in (("params", family.params), ("grid", family.grid), ("ensemble", family.ensemble)):
        if seed_key in keys:
            raise FamilyError(source, f"{section}.{seed_key}",
                              "is set by the campaign (seed_offset + repeat); use repeats and seed_offset")
    if duration_s is not None and "duration_s" in family.grid:
        raise FamilyError(source, "grid.duration_s", "varies the duration; --duration cannot replace it")
    only = {k: list(vs) for k, vs in (only or {}).items()}
    for k, wanted in only.items():
        values = family.grid.get(k, family.ensemble.get(k))
        if values is None:
            grid, ensemble = ", ".join(family.grid) or "none", ", ".join(family.ensemble) or "none"
            raise FamilyError(source, f"grid.{k}", f"--cell {k}: neither a grid nor an ensemble key "
                              f"(grid: {grid}; ensemble: {ensemble})")
        for v in wanted:
            if not any(v == value for value in values):
                raise FamilyError(source, f"{_section(k, family)}.{k}",
                                  f"--cell {k}={v!r}: not one of its values {values!r}")
    base, base_source = _base_mapping(family)
    base_duration = float(base["duration_s"])
    fixed_scenario = {k: v for k, v in family.params.items() if is_scenario_key(k)}
    fixed_config = {k: v for k, v in family.params.items() if not is_scenario_key(k)}
    grid_keys = list(family.grid)
    ens_keys = list(family.ensemble)
    seeds = [family.seed_offset + r for r in range(1, repeats + 1)]
    until = _until(family.success)
    scenarios: dict[str, tuple[dict, float]] = {}
    configs: dict[str, Any] = {}
    cells = []
    for grid_values in itertools.product(*(family.grid[k] for k in grid_keys)):
        values = dict(zip(grid_keys, grid_values))
        if any(values[k] not in vs for k, vs in only.items() if k in values):
            continue
        cell = Cell(values, cell_label(values))
        for ens_values in itertools.product(*(family.ensemble[k] for k in ens_keys)):
            ens = dict(zip(ens_keys, ens_values))
            if any(ens[k] not in vs for k, vs in only.items() if k in ens):
                continue
            varied = {**fixed_scenario, **fixed_config, **values, **ens}
            scen_over = {k: v for k, v in varied.items() if is_scenario_key(k)}
            conf_over = {k: v for k, v in varied.items() if not is_scenario_key(k)}
            mapping, run_duration = _cell_scenario(family, base, base_source, base_duration, scen_over,
                                                   duration_s, scenarios, cell.label)
            for seed in seeds:
                overrides = {**conf_over, seed_key: seed}
                cfg = _cell_config(family, overrides, configs, cell.label, seed_key)
                ticks = ticks_for(run_duration, cfg.sim.control_dt_s)
                spec = RunSpec(_run_id(mapping, overrides, ticks, layout, family.record, until), values, ens,
                               seed, mapping, base_source, overrides, ticks, layout, family.record, compare, until)
                cell.runs.append(spec)
            _check_criteria(family, mapping, run_duration, cell.label)
            _check_faults(family, mapping, layout, cell.label)
        cells.append(cell)
    ids = [r.run_id for c in cells for r in c.runs]
    if len(set(ids)) != len(ids):
        raise FamilyError(source, "grid", "two cells give the same runs (a repeated value?)")
    dt = next(iter(configs.values())).sim.control_dt_s
    return Plan(family, cells, duration_s if duration_s is not None else
                (family.duration_s if family.duration_s is not None else base_duration), seed_key, dt,
                layout, compare)


def _check_layout(family: Family, layout: str, compare: bool) -> None:
    """Options and criteria that the layout cannot honour are errors of the family."""
    source = family.source
    if layout not in LAYOUTS:
        raise FamilyError(source, "layout", f"expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    ros = layout != "direct"
    success = family.success
    if not ros:
        for key, on in (("record", family.record), ("compare_direct", compare),
                        ("success.rejoin_wall_s_max", success.rejoin_wall_s_max is not None),
                        ("success.bag_lost_s_max", success.bag_lost_s_max is not None)):
            if on:
                raise FamilyError(source, key, "needs a ROS layout (layout: processes or single-process); "
                                  "this campaign runs in direct")
    if ros and success.end_when_met:
        raise FamilyError(source, "success.end_when_met", f"ends a run in the direct loop; layout {layout} "
                          "runs the whole scenario (drop end_when_met or run in direct)")
    if success.equal_to_direct and not compare:
        raise FamilyError(source, "success.equal_to_direct",
                          "needs compare_direct: true (or fcp-campaign --compare-direct)")
    if success.bag_lost_s_max is not None and not family.record:
        raise FamilyError(source, "success.bag_lost_s_max", "needs record: true (a bag to lose)")


def _check_faults(family: Family, mapping: dict, layout: str, label: str) -> None:
    """A cell's fault entries that its layout cannot inject (as fcp-launch would refuse them)."""
    source = family.source
    for i, f in enumerate(mapping.get("faults") or []):
        if not isinstance(f, Mapping):
            continue
        if f.get("node") == "recorder" and not (layout != "direct" and family.record):
            raise FamilyError(source, "record", f"cell {label}: faults[{i}] kills the recorder: needs a ROS "
                              "layout and record: true")
        from_start = f.get("fault") == "kill" and f.get("respawn") is False and not f.get("t")
        if layout == "single-process" and f.get("fault") in ("kill", "stop") and not from_start:
            raise FamilyError(source, "layout", f"cell {label}: faults[{i}] ({f.get('fault')} {f.get('node')}) "
                              "needs layout processes (or direct): the single-process layout cannot kill one "
                              "of its nodes alone")


def _cell_scenario(family: Family, base: dict, base_source: str, base_duration: float,
                   overrides: Mapping[str, Any], duration_s: float | None,
                   cache: dict, label: str) -> tuple[dict, float]:
    """The scenario mapping of a cell and its run duration [s] (validated, cached)."""
    key = json.dumps(overrides, sort_keys=True, default=str)
    if key in cache:
        return cache[key]
    source = family.source
    mapping = copy.deepcopy(base)
    run_duration = family.duration_s if family.duration_s is not None else base_duration
    for k, v in overrides.items():
        if k == "duration_s":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise FamilyError(source, f"{_section(k, family)}.{k}", f"expected a duration > 0 s, got {v!r}")
            run_duration = float(v)
            continue
        try:
            set_path(mapping, k, v)
        except ValueError as exc:
            raise FamilyError(source, f"{_section(k, family)}.{k}", str(exc)) from None
    if duration_s is not None:
        run_duration = float(duration_s)
    try:
        parse_scenario(mapping, base_source)
    except ScenarioError as exc:
        bad = next((k for k in overrides if exc.key == k or exc.key.startswith(k + ".")
                    or exc.key.startswith(k + "[")), exc.key)
        raise FamilyError(source, f"{_section(bad, family)}.{bad}" if bad in overrides else f"base.{exc.key}",
                          f"{_message(exc)} (scenario key {exc.key}, cell {label})") from None
    cache[key] = (mapping, run_duration)
    return mapping, run_duration


def _cell_config(family: Family, overrides: Mapping[str, Any], cache: dict, label: str, seed_key: str):
    key = json.dumps(overrides, sort_keys=True, default=str)
    if key in cache:
        return cache[key]
    source = family.source
    try:
        cfg = load_config(overrides=dict(overrides))
        check_segments(cfg)
    except ConfigError as exc:
        message = _message(exc)
        if exc.key == seed_key:
            raise FamilyError(source, "repeats",
                              f"the configuration has no key {seed_key!r}, which the perturbed repeats set "
                              "(this build cannot perturb a run)") from None
        where = f"{_section(exc.key, family)}.{exc.key}" if exc.key in overrides else exc.key
        raise FamilyError(source, where, f"{message} (cell {label})") from None
    cache[key] = cfg
    return cfg


def _terrain_text(terrain) -> str:
    descending = isinstance(terrain, StairsTerrain) and terrain.descending
    return f"{terrain.type!r}" + (" (descending)" if descending else "")


def _check_criteria(family: Family, mapping: dict, run_duration: float, label: str) -> None:
    """Criteria that cannot hold for a cell are errors of the family, not failed runs."""
    source = family.source
    success = family.success
    scenario = parse_scenario(mapping, family.source)
    terrain = scenario.terrain
    if success.all_on_top and not (isinstance(terrain, StairsTerrain) and not terrain.descending):
        raise FamilyError(source, "success.all_on_top",
                          f"needs an ascending stairs terrain; cell {label} has {_terrain_text(terrain)}")
    if success.all_past and goal_x(terrain) is None:
        raise FamilyError(source, "success.all_past",
                          f"needs a box or a descending stairs terrain; cell {label} has {_terrain_text(terrain)}")
    if success.end_when_met and not (success.all_on_top or success.all_past):
        raise FamilyError(source, "success.end_when_met",
                          "ends a run when all_on_top or all_past holds; the family asks for neither")
    started = [c for c in scenario.commands if c.t < run_duration]
    for j, phase in enumerate(success.phases):
        if phase.index >= len(started):
            raise FamilyError(source, f"success.phases[{j}].index",
                              f"the run of cell {label} has {len(started)} command phase(s) within "
                              f"{run_duration:g} s (indices 0..{len(started) - 1}), got {phase.index}")
    for name in family.metrics:
        m = re.match(r"^phases\[(\d+)\]", name)
        if m and int(m.group(1)) >= len(started):
            raise FamilyError(source, "metrics", f"{name}: the run of cell {label} has only "
                              f"{len(started)} command phase(s) within {run_duration:g} s")
