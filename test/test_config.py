"""config/fcp_gait.yaml holds Tables I and II of the paper; every bad value is named.

The shipped parameter file loads into the frozen dataclasses of fcp_gait_ros.core.config with
the numbers of Table I (dimensions and masses) and Table II (gait and joint parameters)
and the time steps of section VI.  Each kind of configuration error produces a
ConfigError whose text names the file and the dotted key.
"""
from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import pytest
import yaml

from fcp_gait_ros.core.config import (ConfigError, FcpConfig, default_config_path, load_config,
                                 paper_overlay_path)

SHIPPED = Path(__file__).resolve().parent.parent / "config" / "fcp_gait.yaml"


@pytest.fixture(scope="module")
def cfg() -> FcpConfig:
    return load_config(SHIPPED)


def test_default_path_is_the_shipped_file():
    assert default_config_path().resolve() == SHIPPED.resolve()
    assert load_config() == load_config(SHIPPED)


def test_frozen(cfg):
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gait.kp = 1.0


def test_table_1_dimensions_and_masses(cfg):
    r = cfg.robot
    # Trunk 0.40 x 0.20 x 0.05 m (w x d x h), 3.0 kg
    assert (r.trunk.width_m, r.trunk.depth_m, r.trunk.height_m, r.trunk.mass_kg) == (0.40, 0.20, 0.05, 3.0)
    # Link 1 and Link 2: 0.2 x 0.04 x 0.04 m, 0.9 kg
    for link in (r.link1, r.link2):
        assert (link.length_m, link.width_m, link.height_m, link.mass_kg) == (0.2, 0.04, 0.04, 0.9)
    # Link 3: 0.3 x 0.02 x 0.02 m, 0.35 kg
    assert (r.link3.length_m, r.link3.width_m, r.link3.height_m, r.link3.mass_kg) == (0.3, 0.02, 0.02, 0.35)
    # Leg tip: radius 0.02 m, 0.017 kg
    assert (r.tip.radius_m, r.tip.mass_kg) == (0.02, 0.017)
    assert r.link_lengths == (0.2, 0.2, 0.3)


def test_table_2_parameters(cfg):
    r, g = cfg.robot, cfg.gait
    assert r.segments == 10 and r.legs == 20                         # N
    assert (g.kp, g.kd) == (600.0, 10.0)                              # K_p, K_d
    a = g.control_area
    assert (a.lx_m, a.ly_m) == (0.6, 0.5)                             # L_x, L_y
    assert (g.midair_x_m, g.midair_y_m, g.midair_z_m) == (0.05, 0.4, 0.1)  # X_up, Y_up, Z_up
    assert (r.half_width_m, r.joint_offset_m) == (0.15, 0.175)        # W, L
    assert g.relay_offset_radius_m == 0.035                           # R
    assert g.target_y_m == 0.375                                      # Y_tgt
    assert g.end_line_x_m == 0.2                                      # X_end
    al = g.allocation
    assert al.obstacle_clearance_m == 0.1                             # H
    assert (al.inner_y_m, al.outer_y_m) == (0.35, 0.3)                # Y_in, Y_out
    # X_fr deviates in the shipped file (docs/paper-notes.md, "Cycle budget"); the
    # paper's value is selectable through the overlay config/paper.yaml.
    assert al.front_x_m == 0.35
    paper = load_config(SHIPPED, overlays=[paper_overlay_path()])
    assert paper.gait.allocation.front_x_m == 0.5                     # X_fr
    s = r.intersegment
    # L_z, k_p and k_y deviate (docs/paper-notes.md, "Load sharing", "Yaw springs"); the
    # paper's values via the overlay.
    assert (a.lz_m, s.pitch_stiffness_nm_per_rad) == (0.45, 300.0)
    assert paper.gait.control_area.lz_m == 0.4                        # L_z
    assert paper.robot.intersegment.pitch_stiffness_nm_per_rad == 150.0   # k_p
    assert (s.pitch_damping_nms_per_rad, s.yaw_damping_nms_per_rad) == (10.0, 10.0)     # d_p, d_y
    assert s.yaw_stiffness_nm_per_rad == 600.0
    assert paper.robot.intersegment.yaw_stiffness_nm_per_rad == 10.0  # k_y


def test_section_6_simulation_values(cfg):
    sim, p = cfg.sim, cfg.gait.propulsion
    assert (sim.physics_dt_s, sim.control_dt_s, sim.gravity_mps2) == (0.001, 0.01, 9.81)
    assert sim.physics_steps_per_tick == 10
    # Delta_1 of VI.B: 0.02 m both sides straight; 0.04 m outer and 0.01 m inner when
    # turning.  The shipped values keep those ratios at 2/5 of the size (docs/paper-notes.md,
    # "Stance"); the paper's values come back with the overlay config/paper.yaml.
    assert (p.straight_m, p.turn_fast_m, p.turn_slow_m) == (0.008, 0.016, 0.004)
    paper = load_config(SHIPPED, overlays=[paper_overlay_path()]).gait.propulsion
    assert (paper.straight_m, paper.turn_fast_m, paper.turn_slow_m) == (0.02, 0.04, 0.01)


def _overlay_and_repeats(path) -> tuple[dict, list]:
    """The overlay's flat keys, and those whose value equals the shipped file's."""
    from fcp_gait_ros.core.config import flatten, load_yaml_params, _flatten_dict
    shipped = flatten(load_config(SHIPPED))
    overlay = _flatten_dict(load_yaml_params(path))
    return overlay, sorted(k for k, v in overlay.items() if shipped[k] == v)


def test_paper_overlay_holds_exactly_the_deviations():
    """config/paper.yaml sets only keys whose shipped value differs from it."""
    overlay, same = _overlay_and_repeats(paper_overlay_path())
    assert overlay, "the overlay is empty"
    assert same == [], f"paper.yaml repeats shipped values: {same}"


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


def test_unknown_key_with_hint(tmp_path):
    tree = _shipped_tree()
    gait = _params(tree)["gait"]
    gait["kpp"] = gait.pop("kp")
    path = _write(tmp_path, tree)
    e = _error(path)
    assert str(e) == f"{path}: gait.kpp: unknown key (did you mean 'gait.kp'?)"
    assert (e.source, e.key) == (str(path), "gait.kpp")


def test_unknown_key_without_hint(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "robot.colour", "red"))
    assert str(_error(path)) == f"{path}: robot.colour: unknown key"


def test_missing_key(tmp_path):
    tree = _shipped_tree()
    del _params(tree)["gait"]["kd"]
    path = _write(tmp_path, tree)
    assert str(_error(path)) == f"{path}: gait.kd: missing key"


@pytest.mark.parametrize("key,value,expected", [
    ("gait.kp", "fast", "expected a number, got 'fast'"),
    ("gait.kp", True, "expected a number, got True"),
    ("robot.segments", 10.5, "expected an integer, got 10.5"),
    ("robot.segments", "10", "expected an integer, got '10'"),
    ("robot.joint_lower_rad", [-1.45, -1.5], "expected a list of 3 numbers, got [-1.45, -1.5]"),
    ("robot.joint_upper_rad", 1.0, "expected a list of 3 numbers, got 1.0"),
    ("gait.in_mode_4_guard", 4, "expected a string, got 4"),
])
def test_wrong_type(tmp_path, key, value, expected):
    path = _write(tmp_path, _set(_shipped_tree(), key, value))
    assert str(_error(path)) == f"{path}: {key}: {expected}"


@pytest.mark.parametrize("key,value", [
    ("robot.link1.mass_kg", 0),
    ("robot.trunk.mass_kg", -3.0),
    ("robot.tip.mass_kg", 0.0),
    ("robot.link3.length_m", -0.3),
    ("robot.link2.length_m", 0.0),
    ("robot.trunk.width_m", 0),
    ("robot.tip.radius_m", -0.02),
])
def test_non_positive_mass_or_length(tmp_path, key, value):
    path = _write(tmp_path, _set(_shipped_tree(), key, value))
    assert str(_error(path)) == f"{path}: {key}: must be > 0, got {float(value)!r}"


@pytest.mark.parametrize("segments", [2, 0, -1])
def test_fewer_than_three_segments(tmp_path, segments):
    path = _write(tmp_path, _set(_shipped_tree(), "robot.segments", segments))
    assert str(_error(path)) == f"{path}: robot.segments: must be >= 3, got {segments}"


def test_three_segments_is_enough(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "robot.segments", 3))
    assert load_config(path).robot.legs == 6


def test_control_area_out_of_reach(tmp_path):
    path = _write(tmp_path, _set(_shipped_tree(), "gait.control_area.lx_m", 2.0))
    text = str(_error(path))
    assert text.startswith(f"{path}: gait.control_area: does not fit the leg's reach: corner (")
    assert "out of reach of links (0.2, 0.2, 0.3) m within the joint limits" in text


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


def test_override_unknown_key_names_it():
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overrides={"gait.kdd": 5.0})
    assert str(info.value) == f"{SHIPPED} (overrides): gait.kdd: unknown key (did you mean 'gait.kd'?)"


def test_override_is_validated():
    with pytest.raises(ConfigError) as info:
        load_config(SHIPPED, overrides={"robot.segments": 2})
    assert str(info.value) == f"{SHIPPED} (with overrides): robot.segments: must be >= 3, got 2"
    assert load_config(SHIPPED, overrides={"gait.kp": 500}).gait.kp == 500.0


def test_compliant_tip_needs_stiffness_and_damping(tmp_path):
    tree = _set(_shipped_tree(), "robot.materials.tip_contact_damping_ns_per_m", 0.0)
    err = _error(_write(tmp_path, tree))
    assert err.key == "robot.materials.tip_contact_stiffness_n_per_m"
    assert "both a stiffness and a damping" in str(err)


def test_load_sharing_values_are_checked(tmp_path):
    err = _error(_write(tmp_path, _set(_shipped_tree(), "gait.stance.load_filter", 1.5)))
    assert err.key == "gait.stance.load_filter" and "(0, 1]" in str(err)
    tree = _set(_set(_shipped_tree(), "gait.stance.load_gain_m", 0.001), "gait.stance.load_target_n", 0.0)
    err = _error(_write(tmp_path, tree, "b.yaml"))
    assert err.key == "gait.stance.load_target_n"


def test_paper_overlay_turns_every_mechanism_not_in_the_paper_off():
    """The shipped file turns on what the paper does not have (docs/paper-notes.md); over
    it, config/paper.yaml turns each of them off again."""
    shipped = load_config(SHIPPED)
    paper = load_config(SHIPPED, overlays=[paper_overlay_path()])

    def mechanisms(c):
        g, m = c.gait, c.robot.materials
        return (g.stance.load_gain_m, m.tip_contact_stiffness_n_per_m, m.tip_contact_damping_ns_per_m,
                g.landing.approach_height_m, g.fore_ready_timeout_s, g.allocation.reach_timeout_s,
                g.propulsion.heading_gain_m_per_rad)
    assert all(v > 0.0 for v in mechanisms(shipped)), mechanisms(shipped)
    assert all(v == 0.0 for v in mechanisms(paper)), mechanisms(paper)
    assert paper.gait.stance.load_single_stance_factor == 1.0
