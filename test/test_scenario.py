"""The scenario schema: the shipped files load, the semantics of the commands, and every
malformed scenario fails with a ScenarioError naming the file, the key and, for a
misspelling, the nearest known key."""
from __future__ import annotations

import copy
import dataclasses

import pytest
import yaml

from fcp_gait_ros.core.errors import FcpInputError
from fcp_gait_ros.core.options import resolve_scenario
from fcp_gait_ros.core.scenario import (
    TERRAIN_TYPES,
    BoxTerrain,
    FlatTerrain,
    HeightfieldTerrain,
    ScenarioError,
    StairsTerrain,
    list_scenarios,
    load_scenario,
    parse_scenario,
    scenario_dir,
)

SHIPPED = {"flat", "turn", "stairs", "rough", "box"}


def _as_file(scenario) -> dict:
    """A scenario back in the file's schema (as bag metadata records it)."""
    terrain = {k: (list(v) if isinstance(v, tuple) else v)
               for k, v in dataclasses.asdict(scenario.terrain).items() if v is not None}
    return {"name": scenario.name, "description": scenario.description, "duration_s": scenario.duration_s,
            "terrain": terrain, "commands": [{"t": c.t, "command": c.command} for c in scenario.commands]}


def test_shipped_scenarios_load_and_round_trip():
    assert SHIPPED <= set(list_scenarios())
    assert scenario_dir().parent.name == "config"
    for name in list_scenarios():
        s = load_scenario(name)
        assert s.name == name and s.source == str(scenario_dir() / f"{name}.yaml")
        assert s.terrain.type in TERRAIN_TYPES
        assert parse_scenario(_as_file(s), source=s.source) == s


def test_every_terrain_type_has_a_model():
    classes = {"flat": FlatTerrain, "stairs": StairsTerrain, "heightfield": HeightfieldTerrain, "box": BoxTerrain}
    assert set(TERRAIN_TYPES) == set(classes)
    for kind, cls in classes.items():
        t = parse_scenario(dict(BASE, terrain={"type": kind, **TERRAINS[kind]})).terrain
        assert type(t) is cls and t.type == kind


def test_terrain_defaults_and_properties():
    st = parse_scenario(dict(BASE, terrain={"type": "stairs", "start_x_m": 1.5, "steps": 3,
                                            "rise_m": 0.2, "run_m": 1.0})).terrain
    assert (st.width_m, st.top_run_m, st.top_run) == (4.0, None, 1.0)
    assert st.top_height_m == pytest.approx(0.6)
    hf = parse_scenario(dict(BASE, terrain={"type": "heightfield", "amplitude_m": 0.05, "seed": 3})).terrain
    assert (hf.start_x_m, hf.size_m, hf.resolution_m, hf.feature_m) == (0.5, (8.0, 4.0), 0.05, 0.2)
    box = parse_scenario(dict(BASE, terrain={"type": "box", "size_m": [1, 2, 1], "position_m": [2, 0]})).terrain
    assert box.size_m == (1.0, 2.0, 1.0) and all(type(v) is float for v in box.size_m + box.position_m)


def test_command_schedule():
    s = parse_scenario({"name": "x", "duration_s": 60, "terrain": {"type": "flat"},
                        "commands": [{"t": 0.0, "command": "forward"}, {"t": 10, "command": " Left "},
                                     {"t": 30.0, "command": "forward"}, {"t": 40.0, "command": "right"}]})
    assert s.duration_s == 60.0 and type(s.duration_s) is float
    assert [c.command for c in s.commands] == ["forward", "left", "forward", "right"]
    assert s.command_at(9.99) == "forward"
    assert s.command_at(10.0) == "left"
    assert s.command_at(35.0) == "forward"
    assert s.command_at(59.0) == "right"


def test_command_before_first_is_stop():
    s = parse_scenario({"name": "x", "duration_s": 5, "terrain": {"type": "flat"},
                        "commands": [{"t": 1.0, "command": "FORWARD"}]})
    assert s.command_at(0.5) == "stop" and s.command_at(1.0) == "forward"
    s = parse_scenario({"name": "x", "duration_s": 5, "terrain": {"type": "flat"}, "commands": []})
    assert s.command_at(3.0) == "stop"


def test_scenarios_are_frozen_and_replace_validates():
    s = load_scenario("flat")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.duration_s = 1.0  # type: ignore[misc]
    assert hash(s) == hash(load_scenario("flat"))
    hf = load_scenario("rough").terrain
    assert dataclasses.replace(hf, seed=9).seed == 9
    with pytest.raises(ValueError):
        dataclasses.replace(hf, seed="nine")


def test_seed_override():
    assert resolve_scenario("rough", 7).terrain.seed == 7
    with pytest.raises(ScenarioError, match=r"terrain\.seed: --seed applies to a heightfield terrain"):
        resolve_scenario("flat", 7)


# --------------------------------------------------------------------------- errors

BASE = {"name": "t", "duration_s": 10.0,
        "terrain": {"type": "stairs", "start_x_m": 1.5, "steps": 3, "rise_m": 0.2, "run_m": 1.0},
        "commands": [{"t": 0.0, "command": "forward"}, {"t": 5.0, "command": "left"}]}
TERRAINS = {"flat": {}, "stairs": {"start_x_m": 1.5, "steps": 3, "rise_m": 0.2, "run_m": 1.0},
            "heightfield": {"amplitude_m": 0.05, "seed": 1}, "box": {"size_m": [1, 1, 0.1], "position_m": [2, 0]}}


def _mutate(path, value, delete=False):
    data = copy.deepcopy(BASE)
    node = data
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize("path,value,delete,key,message", [
    (("colour",), "red", False, "colour",
     "unknown key; known keys here: name, duration_s, terrain, commands, description, faults"),
    (("duration",), 3.0, False, "duration", "unknown key (did you mean 'duration_s'?)"),
    (("source",), "x.yaml", False, "source", "unknown key (the file's path is the source)"),
    (("name",), None, True, "name", "missing key"),
    (("name",), "  ", False, "name", "expected a non-empty string, got '  '"),
    (("name",), 3, False, "name", "expected a string, got 3"),
    (("terrain",), None, True, "terrain", "missing key"),
    (("commands",), None, True, "commands", "missing key"),
    (("duration_s",), "long", False, "duration_s", "expected a number, got 'long'"),
    (("duration_s",), -1.0, False, "duration_s", "must be > 0, got -1.0"),
    (("duration_s",), True, False, "duration_s", "expected a number, got True"),
    (("duration_s",), float("nan"), False, "duration_s", "must be finite, got nan"),
    (("terrain", "type"), "lava", False, "terrain.type",
     "unknown type 'lava'; expected one of: flat, stairs, heightfield, box"),
    (("terrain", "type"), None, True, "terrain.type", "missing key"),
    (("terrain", "rise_m"), None, True, "terrain.rise_m", "missing key"),
    (("terrain", "rise"), 0.2, False, "terrain.rise", "unknown key (did you mean 'terrain.rise_m'?)"),
    (("terrain", "rise_m"), -0.2, False, "terrain.rise_m", "must be > 0, got -0.2"),
    (("terrain", "steps"), 2.5, False, "terrain.steps", "expected an integer, got 2.5"),
    (("terrain", "steps"), 0, False, "terrain.steps", "must be >= 1, got 0"),
    (("terrain", "amplitude_m"), 0.1, False, "terrain.amplitude_m",
     "unknown key; known keys here: start_x_m, steps, rise_m, run_m, width_m, top_run_m, descending, type"),
    (("terrain", "start_x_m"), -1.0, False, "terrain.start_x_m", "must be >= 0, got -1.0"),
    (("terrain", "top_run_m"), 0.0, False, "terrain.top_run_m", "must be > 0, got 0.0"),
    (("commands",), {"t": 0}, False, "commands", "expected a list, got {'t': 0}"),
    (("commands", 1), "left", False, "commands[1]", "expected a mapping, got 'left'"),
    (("commands", 1, "command"), "jump", False, "commands[1].command",
     "unknown command 'jump'; expected one of: forward, left, right, stop"),
    (("commands", 1, "t"), 0.0, False, "commands[1].t",
     "commands must be sorted by strictly increasing t: 0.0 after 0.0"),
    (("commands", 1, "t"), -2.0, False, "commands[1].t", "must be >= 0, got -2.0"),
    (("commands", 1, "t"), 11.0, False, "commands[1].t", "lies after duration_s (10.0), got 11.0"),
    (("commands", 1, "when"), 1.0, False, "commands[1].when", "unknown key; known keys here: t, command, twist"),
    (("commands", 0, "command"), None, True, "commands[0].command", "give exactly one of command (a word) and twist"),
])
def test_malformed_scenarios_name_the_key(tmp_path, path, value, delete, key, message):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(_mutate(path, value, delete)))
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert isinstance(info.value, FcpInputError)
    assert (info.value.source, info.value.key, info.value.message) == (str(f), key, message)
    assert str(info.value) == f"{f}: {key}: {message}"


@pytest.mark.parametrize("terrain,key,words", [
    ({"type": "box", "size_m": [1.0, 2.0], "position_m": [1.0, 0.0]}, "terrain.size_m",
     "expected a list of 3 numbers, got [1.0, 2.0]"),
    ({"type": "box", "size_m": [1.0, 2.0, -0.1], "position_m": [1.0, 0.0]}, "terrain.size_m[2]", "must be > 0"),
    ({"type": "box", "size_m": [1.0, 2.0, 0.1]}, "terrain.position_m", "missing key"),
    ({"type": "heightfield", "amplitude_m": 0.05}, "terrain.seed", "missing key"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": "x"}, "terrain.seed", "expected an integer"),
    ({"type": "heightfield", "amplitude_m": -0.05, "seed": 1}, "terrain.amplitude_m", "must be >= 0"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": 1, "size_m": [8.0, "wide"]}, "terrain.size_m[1]",
     "expected a number"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": 1, "size_m": [0.08, 4.0]}, "terrain.resolution_m",
     "at most half of the patch size"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": 1, "feature_m": 0.01}, "terrain.feature_m",
     "must be >= terrain.resolution_m"),
    ({"type": "flat", "rise_m": 0.2}, "terrain.rise_m", "unknown key"),
    ("flat", "terrain", "expected a mapping, got 'flat'"),
])
def test_malformed_terrains(terrain, key, words):
    data = dict(BASE, terrain=terrain)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source="inline.yaml")
    assert info.value.key == key and str(info.value).startswith(f"inline.yaml: {key}: ")
    assert words in info.value.message


def test_unknown_key_is_reported_before_a_missing_one():
    data = dict(BASE)
    data["durations"] = data.pop("duration_s")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source="inline.yaml")
    assert info.value.key == "durations" and "did you mean 'duration_s'" in info.value.message


def test_file_errors(tmp_path):
    missing = tmp_path / "missing.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(missing)
    assert str(info.value) == f"{missing}: <file>: no such scenario file"
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    bad.write_text("- a list\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value) == f"{bad}: <file>: expected a mapping at the top level"
