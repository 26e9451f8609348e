"""Every node declares the whole parameter schema, typed and described; values come from
parameter files and -p overrides; a misspelled or undeclared override is a clear error
(in the node and, before anything starts, in fcp-launch)."""
from __future__ import annotations

import pytest

from fcp_gait_ros.core.config import default_config_path, describe, flatten, load_config, paper_overlay_path

pytestmark = pytest.mark.ros


def _leg(context, *ros_args, leg="L3"):
    from fcp_gait_ros.ros.leg_node import LegNode
    return LegNode(leg, context=context, cli_args=["--ros-args", *ros_args] if ros_args else None)


def test_every_config_key_is_declared_with_type_and_description(rclpy_context):
    from rcl_interfaces.msg import ParameterType
    node = _leg(rclpy_context)
    try:
        flat = flatten(load_config())
        declared = {p: node.node.describe_parameter(p) for p in flat}
        kinds = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
        for name, value in flat.items():
            d = declared[name]
            want = ParameterType.PARAMETER_DOUBLE_ARRAY if isinstance(value, list) else kinds[type(value)]
            assert d.type == want, name
            assert d.read_only, name
            assert d.description and d.description == describe()[name], name    # the schema's
        assert "K_p of eq. (1)" in declared["gait.kp"].description
        assert node.node.get_parameter("segment").value == 3
        assert node.node.get_parameter("side").value == "L"
        assert node.cfg == load_config()
        assert node.node.get_fully_qualified_name() == "/fcp/leg_L3"
    finally:
        node.destroy()


def test_params_file_overlay_and_overrides(rclpy_context):
    node = _leg(rclpy_context, "--params-file", str(default_config_path()), "--params-file",
                str(paper_overlay_path()), "-p", "gait.kp:=500", "-p", "robot.joint_lower_rad:=[-1.5, -1.5, -2.8]")
    try:
        expect = load_config(None, {"gait.kp": 500.0, "robot.joint_lower_rad": [-1.5, -1.5, -2.8]},
                             [paper_overlay_path()])
        assert node.cfg == expect
        assert node.cfg.gait.kp == 500.0 and isinstance(node.cfg.gait.kp, float)   # 500 taken as a float
    finally:
        node.destroy()


def test_misspelled_override_is_an_error_naming_it(rclpy_context):
    from fcp_gait_ros.ros.params import ParameterError
    with pytest.raises(ParameterError, match=r"unknown parameter 'gait\.kpp' \(did you mean 'gait\.kp'\?\)"):
        _leg(rclpy_context, "-p", "gait.kpp:=500.0")


def test_wrong_type_and_invalid_value_are_errors(rclpy_context):
    from fcp_gait_ros.core.config import ConfigError
    from fcp_gait_ros.ros.params import ParameterError
    with pytest.raises(ParameterError, match="gait.kp"):
        _leg(rclpy_context, "-p", "gait.kp:=fast")
    with pytest.raises(ConfigError, match="gait.kd"):
        _leg(rclpy_context, "-p", "gait.kd:=-1.0")
    with pytest.raises(ParameterError, match="segment"):
        _leg(rclpy_context, "-p", "segment:=11")


def test_leg_node_executable_exits_2_on_a_misspelled_parameter(procs):
    p = procs.start_module("fcp_gait_ros.ros.leg_node", "R2", "--ros-args", "-p", "sim.comand_deadline_s:=2.0",
                           timeout=60)
    assert p.wait(60) == 2
    out = p.output()
    assert "unknown parameter 'sim.comand_deadline_s'" in out and "sim.command_deadline_s" in out
    assert "Traceback" not in out


@pytest.mark.parametrize("args, message", [
    (["--param", "gait.kpp:=500.0"], "gait.kpp: unknown key (did you mean 'gait.kp'?)"),
    (["--ros-args", "-p", "robot.segmentz:=6"], "robot.segmentz: unknown key"),
    (["--param", "gait.kp"], "expected key:=value"),
    (["--scenario", "no_such_scenario"], "no such scenario file"),
    (["--scenario", "flat", "--seed", "3"], "--seed applies to a heightfield"),
    (["--params", "/nonexistent.yaml"], "no such parameter file"),
    (["--layout", "direct", "--only", "legs"], "--only needs --layout processes"),
    (["--only", "L99"], "--only"),
    (["--layout", "groups:21"], "--layout groups:21: K must be at most the 20 legs"),
    (["--duration", "-1"], "duration must be > 0"),
])
def test_launcher_validates_before_starting_anything(procs, tmp_path, args, message):
    run_dir = tmp_path / "run"
    p = procs.start_module("fcp_gait_ros.launch.cli", *args, "--run-dir", run_dir, timeout=60)
    assert p.wait(60) == 2
    out = p.output()
    assert message in out, out
    assert out.count("\n") <= 2 and "Traceback" not in out
    assert not (run_dir / "logs").exists()      # no node was started


def test_groups_layout_takes_a_positive_number_of_legs_per_process():
    import argparse

    from fcp_gait_ros.launch.cli import group_size, layout_type
    assert layout_type("groups:2") == "groups:2" and group_size("groups:2") == 2
    assert layout_type("processes") == "processes" and group_size("processes") is None
    for bad in ("groups:0", "groups:-1", "groups:x", "groups:", "group:2"):
        with pytest.raises(argparse.ArgumentTypeError, match="groups:K"):
            layout_type(bad)
