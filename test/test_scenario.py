"""Scenario files: the shipped ones load, malformed ones fail naming file and key."""
from __future__ import annotations

import copy

import pytest
import yaml

from fcp_gait_ros.core.scenario import (BoxTerrain, FlatTerrain, HeightfieldTerrain, ScenarioError,
                                   StairsTerrain, list_scenarios, load_scenario, parse_scenario)

SHIPPED = {"flat", "turn", "stairs", "rough", "box"}


def test_shipped_scenarios_load():
    assert SHIPPED <= set(list_scenarios())
    for name in list_scenarios():
        s = load_scenario(name)
        assert s.name == name
        assert s.duration_s > 0
        assert s.commands and s.commands[0].t == 0.0


def test_flat_and_turn():
    flat = load_scenario("flat")
    assert isinstance(flat.terrain, FlatTerrain) and flat.duration_s == 30.0
    assert [c.command for c in flat.commands] == ["forward"]
    turn = load_scenario("turn")
    assert turn.duration_s == 60.0
    assert [(c.t, c.command) for c in turn.commands] == [
        (0.0, "forward"), (10.0, "left"), (30.0, "forward"), (40.0, "right")]
    assert turn.command_at(9.99) == "forward"
    assert turn.command_at(10.0) == "left"
    assert turn.command_at(35.0) == "forward"
    assert turn.command_at(59.0) == "right"


def test_stairs_rough_box():
    st = load_scenario("stairs").terrain
    assert isinstance(st, StairsTerrain)
    assert (st.steps, st.rise_m, st.run_m, st.start_x_m) == (3, 0.2, 1.0, 1.5)
    assert st.top_height_m == pytest.approx(0.6)
    assert load_scenario("stairs").duration_s == 120.0
    hf = load_scenario("rough").terrain
    assert isinstance(hf, HeightfieldTerrain) and hf.amplitude_m == 0.05 and isinstance(hf.seed, int)
    box = load_scenario("box").terrain
    assert isinstance(box, BoxTerrain) and box.size_m[2] == 0.15


def test_issue_example_schema_is_accepted():
    data = yaml.safe_load("""
name: stairs
duration_s: 60.0
terrain:
  type: stairs
  start_x_m: 1.5
  steps: 3
  rise_m: 0.2
  run_m: 1.0
  width_m: 4.0
commands:
  - {t: 0.0, command: forward}
""")
    s = parse_scenario(data)
    assert s.terrain.top_run == 1.0 and s.command_at(0.0) == "forward"


def test_command_before_first_is_stop():
    s = parse_scenario({"name": "x", "duration_s": 5, "terrain": {"type": "flat"},
                        "commands": [{"t": 1.0, "command": "FORWARD"}]})
    assert s.command_at(0.5) == "stop" and s.command_at(1.0) == "forward"
    s = parse_scenario({"name": "x", "duration_s": 5, "terrain": {"type": "flat"}, "commands": []})
    assert s.command_at(3.0) == "stop"


BASE = {"name": "t", "duration_s": 10.0,
        "terrain": {"type": "stairs", "start_x_m": 1.5, "steps": 3, "rise_m": 0.2, "run_m": 1.0},
        "commands": [{"t": 0.0, "command": "forward"}, {"t": 5.0, "command": "left"}]}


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


@pytest.mark.parametrize("path,value,delete,key,words", [
    (("colour",), "red", False, "colour", "unknown key"),
    (("duration",), 3.0, False, "duration", "did you mean 'duration_s'"),
    (("name",), None, True, "name", "missing key"),
    (("terrain",), None, True, "terrain", "missing key"),
    (("commands",), None, True, "commands", "missing key"),
    (("duration_s",), "long", False, "duration_s", "expected a number"),
    (("duration_s",), -1.0, False, "duration_s", "must be > 0"),
    (("duration_s",), True, False, "duration_s", "expected a number"),
    (("terrain", "type"), "lava", False, "terrain.type", "unknown terrain type"),
    (("terrain", "type"), None, True, "terrain.type", "missing key"),
    (("terrain", "rise_m"), None, True, "terrain.rise_m", "missing key"),
    (("terrain", "rise_m"), -0.2, False, "terrain.rise_m", "must be > 0"),
    (("terrain", "steps"), 2.5, False, "terrain.steps", "expected an integer"),
    (("terrain", "steps"), 0, False, "terrain.steps", "must be >= 1"),
    (("terrain", "amplitude_m"), 0.1, False, "terrain.amplitude_m", "unknown key"),
    (("terrain", "start_x_m"), -1.0, False, "terrain.start_x_m", "must be >= 0"),
    (("commands",), {"t": 0}, False, "commands", "expected a list"),
    (("commands", 1, "command"), "jump", False, "commands[1].command", "unknown command"),
    (("commands", 1, "t"), 0.0, False, "commands[1].t", "sorted"),
    (("commands", 1, "t"), -2.0, False, "commands[1].t", "must be >= 0"),
    (("commands", 1, "t"), 11.0, False, "commands[1].t", "after duration_s"),
    (("commands", 1, "when"), 1.0, False, "commands[1].when", "unknown key"),
    (("commands", 0, "command"), None, True, "commands[0].command", "missing key"),
])
def test_malformed_scenarios_name_the_key(tmp_path, path, value, delete, key, words):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(_mutate(path, value, delete)))
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert info.value.key == key
    assert str(f) in str(info.value)
    assert words in str(info.value)


@pytest.mark.parametrize("terrain,key", [
    ({"type": "box", "size_m": [1.0, 2.0], "position_m": [1.0, 0.0]}, "terrain.size_m"),
    ({"type": "box", "size_m": [1.0, 2.0, -0.1], "position_m": [1.0, 0.0]}, "terrain.size_m[2]"),
    ({"type": "box", "size_m": [1.0, 2.0, 0.1]}, "terrain.position_m"),
    ({"type": "heightfield", "amplitude_m": 0.05}, "terrain.seed"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": "x"}, "terrain.seed"),
    ({"type": "heightfield", "amplitude_m": -0.05, "seed": 1}, "terrain.amplitude_m"),
    ({"type": "heightfield", "amplitude_m": 0.05, "seed": 1, "size_m": [8.0, "wide"]}, "terrain.size_m[1]"),
    ({"type": "flat", "rise_m": 0.2}, "terrain.rise_m"),
    ("flat", "terrain"),
])
def test_malformed_terrains(terrain, key):
    data = dict(BASE, terrain=terrain)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source="inline.yaml")
    assert info.value.key == key and str(info.value).startswith("inline.yaml: ")


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    bad.write_text("- a list\n")
    with pytest.raises(ScenarioError, match="mapping at the top level"):
        load_scenario(bad)


def test_scenarios_are_frozen():
    s = load_scenario("flat")
    with pytest.raises(Exception):
        s.duration_s = 1.0  # type: ignore[misc]
