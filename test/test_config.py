"""The configuration schema, its errors, and the paper overlay.

* The schema (fcp_gait_ros.core.config): every key is typed, bounded where it must be and
  described; the shipped file sets exactly the keys of the schema; unknown keys, missing
  keys, wrong types, non-positive lengths and masses and the checks between keys each
  give a ConfigError whose text names the file, the dotted key and, for a misspelling,
  the nearest known key.
* The paper overlay: config/paper.yaml over the shipped file gives every value of
  Tables I and II and of section VI of the paper (written out below from the paper),
  and turns off every mechanism the paper does not have.

The shipped, tuned values themselves are not pinned here: tuning edits the YAML file,
not this test.
"""
from __future__ import annotations

import copy
import dataclasses
import typing
from pathlib import Path

import pytest
import yaml

from fcp_gait_ros.core.config import (
    ConfigError,
    FcpConfig,
    default_config_path,
    describe,
    flatten,
    from_flat,
    load_config,
    paper_overlay_path,
    replace_flat,
)
from fcp_gait_ros.core.errors import FcpInputError, nearest
from fcp_gait_ros.core.schema import leaf_fields

SHIPPED = Path(__file__).resolve().parent.parent / "config" / "fcp_gait.yaml"
SCHEMA = leaf_fields(FcpConfig)

# --------------------------------------------------------------------------- the paper
# Table I (dimensions, w x d x h [m], mass [kg]).
PAPER_TABLE_I = {
    "robot.trunk.width_m": 0.40, "robot.trunk.depth_m": 0.20, "robot.trunk.height_m": 0.05,
    "robot.trunk.mass_kg": 3.0,
    "robot.link1.length_m": 0.2, "robot.link1.width_m": 0.04, "robot.link1.height_m": 0.04,
    "robot.link1.mass_kg": 0.9,
    "robot.link2.length_m": 0.2, "robot.link2.width_m": 0.04, "robot.link2.height_m": 0.04,
    "robot.link2.mass_kg": 0.9,
    "robot.link3.length_m": 0.3, "robot.link3.width_m": 0.02, "robot.link3.height_m": 0.02,
    "robot.link3.mass_kg": 0.35,
    "robot.tip.radius_m": 0.02, "robot.tip.mass_kg": 0.017,
}
# Table II (parameters [MKS]): key -> (the paper's symbol, value).
PAPER_TABLE_II = {
    "robot.segments": ("N", 10),
    "gait.kp": ("K_p", 600.0),
    "gait.kd": ("K_d", 10.0),
    "gait.control_area.lx_m": ("L_x", 0.6),
    "gait.control_area.ly_m": ("L_y", 0.5),
    "gait.control_area.lz_m": ("L_z", 0.4),
    "gait.midair_x_m": ("X_up", 0.05),
    "gait.midair_y_m": ("Y_up", 0.4),
    "gait.midair_z_m": ("Z_up", 0.1),
    "robot.half_width_m": ("W", 0.15),
    "robot.joint_offset_m": ("L", 0.175),
    "gait.relay_offset_radius_m": ("R", 0.035),
    "gait.target_y_m": ("Y_tgt", 0.375),
    "gait.end_line_x_m": ("X_end", 0.2),
    "gait.allocation.obstacle_clearance_m": ("H", 0.1),
    "gait.allocation.front_x_m": ("X_fr", 0.5),
    "gait.allocation.inner_y_m": ("Y_in", 0.35),
    "gait.allocation.outer_y_m": ("Y_out", 0.3),
    "robot.intersegment.pitch_stiffness_nm_per_rad": ("k_p", 150.0),
    "robot.intersegment.yaw_stiffness_nm_per_rad": ("k_y", 10.0),
    "robot.intersegment.pitch_damping_nms_per_rad": ("d_p", 10.0),
    "robot.intersegment.yaw_damping_nms_per_rad": ("d_y", 10.0),
}
# Section VI: time steps, gravity; VI.B: Delta_1 straight, and outer / inner when turning.
PAPER_SECTION_VI = {
    "sim.physics_dt_s": 0.001, "sim.control_dt_s": 0.01, "sim.gravity_mps2": 9.81,
    "gait.propulsion.straight_m": 0.02, "gait.propulsion.turn_fast_m": 0.04,
    "gait.propulsion.turn_slow_m": 0.01,
}


@pytest.fixture(scope="module")
def cfg() -> FcpConfig:
    return load_config(SHIPPED)


@pytest.fixture(scope="module")
def paper() -> dict:
    return flatten(load_config(SHIPPED, overlays=[paper_overlay_path()]))


@pytest.mark.parametrize("key,value", sorted(PAPER_TABLE_I.items()))
def test_paper_overlay_gives_table_1(paper, key, value):
    assert paper[key] == value


@pytest.mark.parametrize("key,symbol,value", sorted((k, s, v) for k, (s, v) in PAPER_TABLE_II.items()))
def test_paper_overlay_gives_table_2(paper, key, symbol, value):
    assert paper[key] == value, symbol
    assert symbol in describe()[key], f"the description of {key} does not name {symbol}"


@pytest.mark.parametrize("key,value", sorted(PAPER_SECTION_VI.items()))
def test_paper_overlay_gives_section_6(paper, key, value):
    assert paper[key] == value


def test_paper_overlay_holds_exactly_the_deviations(cfg):
    """config/paper.yaml sets only keys whose shipped value differs from it."""
    from fcp_gait_ros.core.config import _flatten_dict, load_yaml_params
    overlay = _flatten_dict(load_yaml_params(paper_overlay_path()))
    shipped = flatten(cfg)
    assert overlay, "the overlay is empty"
    assert set(overlay) <= set(shipped)
    assert [k for k, v in overlay.items() if shipped[k] == v] == [], "paper.yaml repeats shipped values"


def test_paper_overlay_turns_every_mechanism_not_in_the_paper_off():
    """Over the shipped file, config/paper.yaml turns off each mechanism the paper does not
    have (docs/paper-notes.md): whatever the shipped file tunes them to."""
    paper = load_config(SHIPPED, overlays=[paper_overlay_path()])
    g, m = paper.gait, paper.robot.materials
    assert (g.stance.load_gain_m, m.tip_contact_stiffness_n_per_m, m.tip_contact_damping_ns_per_m,
            g.landing.approach_height_m, g.fore_ready_timeout_s, g.allocation.reach_timeout_s,
            g.propulsion.heading_gain_m_per_rad, g.midair_timeout_s) == (0.0,) * 8
    assert (g.stance.hold_support, g.stance.brace_at_target, g.stance.propel_in_single_stance,
            g.lift_when_fore_ready) == (False, False, True, False)
    assert g.stance.load_single_stance_factor == 1.0


# --------------------------------------------------------------------------- the schema

def _base(annotation):
    return typing.get_origin(annotation) or annotation


def test_every_key_is_typed_and_described():
    for key, info in SCHEMA.items():
        kind = _base(info.annotation)
        assert kind in (float, int, bool, tuple, typing.Literal), (key, info.annotation)
        assert info.description and info.description.strip(), f"{key} has no description"


def test_the_shipped_file_sets_every_key_of_the_schema(cfg):
    assert set(flatten(cfg)) == set(SCHEMA)
    assert default_config_path().resolve() == SHIPPED.resolve()
    assert load_config() == cfg


def test_values_keep_their_types(cfg):
    """A YAML integer where a number is expected is taken as a float; nothing else moves."""
    for key, value in flatten(cfg).items():
        kind = _base(SCHEMA[key].annotation)
        expected = {float: float, int: int, bool: bool, tuple: list, typing.Literal: str}[kind]
        assert type(value) is expected, (key, value)
    assert type(load_config(SHIPPED, overrides={"gait.kp": 500}).gait.kp) is float


def test_frozen_hashable_and_round_trip(cfg):
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gait.kp = 1.0
    assert hash(cfg) == hash(load_config(SHIPPED))
    assert from_flat(flatten(cfg)) == cfg
    assert replace_flat(cfg, {"gait.kp": 500.0}).gait.kp == 500.0
    assert replace_flat(cfg, {"gait.kp": 500.0}).gait.kd == cfg.gait.kd


def test_direct_construction_is_validated_too(cfg):
    with pytest.raises(ValueError, match="greater than 0"):
        dataclasses.replace(cfg.gait, kp=-1.0)


def _bounds(key: str) -> dict:
    """The bounds the schema declares for ``key``: {"gt": 0, "le": 1, ...}."""
    return {name: getattr(m, name) for m in SCHEMA[key].metadata
            for name in ("gt", "ge", "lt", "le") if getattr(m, name, None) is not None}


def test_lengths_masses_and_gains_are_bounded():
    """Every length and mass of the robot, and every time step and gain, must be > 0."""
    must_be_positive = [k for k in SCHEMA if k.startswith(("robot.trunk.", "robot.link", "robot.tip."))]
    must_be_positive += ["robot.half_width_m", "robot.joint_offset_m", "gait.kp", "gait.kd",
                         "gait.control_area.lx_m", "gait.control_area.ly_m", "gait.control_area.lz_m",
                         "sim.physics_dt_s", "sim.control_dt_s", "sim.gravity_mps2"]
    for key in must_be_positive:
        assert _bounds(key) == {"gt": 0}, key
    assert _bounds("robot.segments") == {"ge": 3}
    assert _bounds("gait.stance.load_filter") == {"gt": 0, "le": 1}


# --------------------------------------------------------------------------- errors

def _shipped_tree() -> dict:
    return yaml.safe_load(SHIPPED.read_text())


def _params(tree: dict) -> dict:
    return tree["/**"]["ros__parameters"]


def _write(tmp_path: Path, tree, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(tree if isinstance(tree, str) else yaml.safe_dump(tree, sort_keys=False))
    return path


def _set(tree: dict, dotted: str, value) -> dict:
    tree = copy.deepcopy(tree)
    node = _params(tree)
    *parents, leaf = dotted.split(".")
    for p in parents:
        node = node[p]
    node[leaf] = value
    return tree


def _error(path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return info.value


def test_error_type_names_file_and_key(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "gait.kp", -1.0))
    e = _error(path)
    assert isinstance(e, FcpInputError) and isinstance(e, ValueError)
    assert (e.source, e.key, e.message) == (str(path), "gait.kp", "must be > 0, got -1.0")
    assert str(e) == f"{path}: gait.kp: must be > 0, got -1.0"


def test_unknown_key_with_hint(tmp_path):
    tree = _shipped_tree()
    gait = _params(tree)["gait"]
    gait["kpp"] = gait.pop("kp")
    path = _write(tmp_path, tree)
    assert str(_error(path)) == f"{path}: gait.kpp: unknown key (did you mean 'gait.kp'?)"


def test_misspelled_section_hints_the_whole_key(tmp_path):
    tree = _shipped_tree()
    gait = _params(tree)["gait"]
    gait["stanse"] = gait.pop("stance")
    path = _write(tmp_path, tree)
    text = str(_error(path))
    assert text.startswith(f"{path}: gait.stanse.")
    assert "(did you mean 'gait.stance." in text


def test_unknown_key_without_hint_lists_the_keys_there(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "operator.colour", "red"))
    assert str(_error(path)) == (f"{path}: operator.colour: unknown key; "
                                 "known keys here: default_speed_mps, initial_command, twist_deadband, "
                                 "twist_reject_angular_rad_per_s, twist_reject_linear_mps")


def test_missing_key(tmp_path):
    tree = _shipped_tree()
    del _params(tree)["gait"]["kd"]
    path = _write(tmp_path, tree)
    assert str(_error(path)) == f"{path}: gait.kd: missing key"


def test_unknown_key_is_reported_before_a_missing_one(tmp_path):
    tree = _shipped_tree()
    del _params(tree)["sim"]["gravity_mps2"]
    _params(tree)["sim"]["gravity"] = 9.81
    assert _error(_write(tmp_path, tree)).key == "sim.gravity"


@pytest.mark.parametrize("key,value,expected", [
    ("gait.kp", "fast", "expected a number, got 'fast'"),
    ("gait.kp", True, "expected a number, got True"),
    ("gait.kp", float("nan"), "must be finite, got nan"),
    ("gait.kp", [600.0], "expected a number, got [600.0]"),
    ("robot.segments", 10.5, "expected an integer, got 10.5"),
    ("robot.segments", "10", "expected an integer, got '10'"),
    ("robot.segments", True, "expected an integer, got True"),
    ("gait.allocation.hold_heading", 1, "expected true or false, got 1"),
    ("robot.joint_lower_rad", [-1.45, -1.5], "expected a list of 3 numbers, got [-1.45, -1.5]"),
    ("robot.joint_upper_rad", 1.0, "expected a list of 3 numbers, got 1.0"),
    ("robot.joint_upper_rad", [1.45, "x", 0.0], None),
    ("gait.in_mode_4_guard", 4, "must be one of partner_in_stance, literal; got 4"),
    ("operator.initial_command", "jump", "must be one of forward, left, right, stop; got 'jump'"),
])
def test_wrong_type(tmp_path, key, value, expected):
    path = _write(tmp_path, _set(_shipped_tree(), key, value))
    e = _error(path)
    if expected is None:                       # an element of a list: the key names it
        assert str(e) == f"{path}: {key}[1]: expected a number, got 'x'"
    else:
        assert str(e) == f"{path}: {key}: {expected}"


@pytest.mark.parametrize("key", sorted(k for k in SCHEMA if _base(SCHEMA[k].annotation) in (float, int)))
def test_every_number_rejects_text(tmp_path, key):
    e = _error(_write(tmp_path, _set(_shipped_tree(), key, "text")))
    assert e.key == key and e.message.startswith("expected ")


@pytest.mark.parametrize("key,value", [
    ("robot.link1.mass_kg", 0),
    ("robot.trunk.mass_kg", -3.0),
    ("robot.tip.mass_kg", 0.0),
    ("robot.link3.length_m", -0.3),
    ("robot.trunk.width_m", 0),
    ("robot.tip.radius_m", -0.02),
    ("sim.control_dt_s", 0),
])
def test_non_positive_mass_or_length(tmp_path, key, value):
    path = _write(tmp_path, _set(_shipped_tree(), key, value))
    assert str(_error(path)) == f"{path}: {key}: must be > 0, got {value!r}"


@pytest.mark.parametrize("key,value,bound", [
    ("gait.midair_z_m", -0.1, ">= 0"),
    ("robot.materials.tip_restitution", -0.5, ">= 0"),
    ("sim.solver_iterations", 0, ">= 1"),
    ("gait.stance.load_filter", 1.5, "<= 1"),
])
def test_other_bounds(tmp_path, key, value, bound):
    path = _write(tmp_path, _set(_shipped_tree(), key, value))
    assert str(_error(path)) == f"{path}: {key}: must be {bound}, got {value!r}"


@pytest.mark.parametrize("segments", [2, 0, -1])
def test_fewer_than_three_segments(tmp_path, segments):
    path = _write(tmp_path, _set(_shipped_tree(), "robot.segments", segments))
    assert str(_error(path)) == f"{path}: robot.segments: must be >= 3, got {segments}"


def test_three_segments_is_enough(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "robot.segments", 3))
    assert load_config(path).robot.legs == 6


# --------------------------------------------------------------------------- checks between keys

@pytest.mark.parametrize("changes,key,words", [
    ({"robot.joint_lower_rad": [-1.45, 2.8, -2.8]}, "robot.joint_lower_rad", "motor 2: lower limit 2.8 is not below"),
    ({"sim.control_dt_s": 0.0105}, "sim.control_dt_s", "whole multiple of sim.physics_dt_s"),
    ({"robot.half_width_m": 0.2}, "robot.half_width_m", "inside the trunk"),
    ({"robot.joint_offset_m": 0.1}, "robot.joint_offset_m", "outside the trunk"),
    ({"robot.materials.tip_contact_damping_ns_per_m": 0.0}, "robot.materials.tip_contact_stiffness_n_per_m",
     "both a stiffness and a damping"),
    ({"gait.stance.load_gain_m": 0.001, "gait.stance.load_target_n": 0.0}, "gait.stance.load_target_n",
     "must be positive when gait.stance.load_gain_m shares the load"),
    ({"gait.control_area.lx_m": 2.0}, "gait.control_area",
     "does not fit the leg's reach: corner ("),
])
def test_consistency_checks_name_the_key(tmp_path, changes, key, words):
    tree = _shipped_tree()
    for k, v in changes.items():
        tree = _set(tree, k, v)
    path = _write(tmp_path, tree)
    e = _error(path)
    assert e.key == key and str(e).startswith(f"{path}: {key}: ") and words in str(e)


def test_a_rigid_tip_has_neither_stiffness_nor_damping(tmp_path):
    tree = _set(_set(_shipped_tree(), "robot.materials.tip_contact_damping_ns_per_m", 0.0),
                "robot.materials.tip_contact_stiffness_n_per_m", 0.0)
    assert load_config(_write(tmp_path, tree)).robot.materials.tip_contact_stiffness_n_per_m == 0.0


# --------------------------------------------------------------------------- files, overlays, overrides

def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.yaml"
    assert str(_error(path)) == f"{path}: <file>: no such parameter file"


def test_invalid_yaml(tmp_path):
    path = _write(tmp_path, "/**:\n  ros__parameters:\n    robot: [unclosed\n")
    assert str(_error(path)).startswith(f"{path}: <file>: not valid YAML: ")


def test_not_a_mapping(tmp_path):
    path = _write(tmp_path, "- just\n- a list\n")
    assert str(_error(path)) == f"{path}: <file>: expected a mapping at the top level"


def test_section_without_ros_parameters(tmp_path):
    tree = _shipped_tree()
    tree["leg_L1"] = {"parameters": {}}
    path = _write(tmp_path, tree)
    assert str(_error(path)) == f"{path}: leg_L1: expected a 'ros__parameters' mapping"


def test_empty_ros_parameters_section(tmp_path):
    path = _write(tmp_path, "/**:\n  ros__parameters:\n")
    assert str(_error(path)) == f"{path}: /**: expected a 'ros__parameters' mapping"


def test_overlay_sets_only_known_keys(tmp_path):
    overlay = _write(tmp_path, {"/**": {"ros__parameters": {"gait": {"kpp": 1.0}}}})
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overlays=[overlay])
    assert str(info.value) == f"{overlay}: gait.kpp: unknown key (did you mean 'gait.kp'?)"


def test_overlay_values_are_validated(tmp_path):
    overlay = _write(tmp_path, {"/**": {"ros__parameters": {"gait": {"kp": -1.0}}}})
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overlays=[overlay])
    assert str(info.value) == f"{SHIPPED} + {overlay}: gait.kp: must be > 0, got -1.0"


def test_override_unknown_key_names_it():
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overrides={"gait.kdd": 5.0})
    assert str(info.value) == f"{SHIPPED} (overrides): gait.kdd: unknown key (did you mean 'gait.kd'?)"


def test_override_is_validated():
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overrides={"robot.segments": 2})
    assert str(info.value) == f"{SHIPPED} (with overrides): robot.segments: must be >= 3, got 2"


def test_replace_flat_names_its_source(cfg):
    with pytest.raises(ConfigError) as info:
        replace_flat(cfg, {"gait.landing.max_search": 0.1}, source="test")
    assert str(info.value) == "test: gait.landing.max_search: unknown key (did you mean 'gait.landing.max_search_m'?)"


# --------------------------------------------------------------------------- the nearest-name helper

@pytest.mark.parametrize("key,expected", [
    ("gait.kpp", "gait.kp"),                                     # a sibling, by its last part
    ("sim.comand_deadline_s", "sim.command_deadline_s"),
    ("gait.stanse.load_gain_m", "gait.stance.load_gain_m"),      # a misspelled section
    ("robot.colour", None),
    ("commands[1].when", None),       # a long shared prefix alone does not make a hint
])
def test_nearest(key, expected):
    known = list(SCHEMA) + ["commands[1].t", "commands[1].command"]
    assert nearest(key, known) == expected


def test_infinity_is_not_a_number():
    with pytest.raises(ConfigError, match=r"sim\.gravity_mps2: must be finite, got inf"):
        load_config(SHIPPED, overrides={"sim.gravity_mps2": float("inf")})
