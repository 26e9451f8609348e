"""Packaging: both package.xml files are valid, and they agree with setup.py and the venv.

* package.xml (fcp_gait_ros, ament_python) and msg_defs/package.xml (fcp_gait_msgs,
  ament_cmake) parse and validate with catkin_pkg;
* the Python libraries setup.py installs are the rosdep keys package.xml lists, and
  requirements.txt pins each of them;
* the ROS packages package.xml depends on are installed in this interpreter;
* every data file of setup.py exists and is installed into the venv's share folder;
* setup.py installs every sub-package of fcp_gait_ros, and nothing else;
* every console_scripts target imports and is callable, and is the installed entry point.
"""
from __future__ import annotations

import importlib
import importlib.metadata
import os
import re
import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# pip name (setup.py install_requires) -> rosdep key (package.xml), from rosdistro's
# rosdep/python.yaml.  `mcap` has no key of its own: the mcap-ros2-support key installs
# the pip package mcap-ros2-support, which requires mcap.
PIP_TO_ROSDEP = {
    "numpy": "python3-numpy",
    "pyyaml": "python3-yaml",
    "pydantic": "python3-pydantic",
    "pybullet": "python3-pybullet-pip",
    "mcap": "mcap-ros2-support",
    "mcap-ros2-support": "mcap-ros2-support",
    "rosbags": "python3-rosbags-pip",
    "matplotlib": "python3-matplotlib",
    "psutil": "python3-psutil",
    "tqdm": "python3-tqdm",
    "setproctitle": "python3-setproctitle",
}
# ROS packages package.xml depends on, and the module that proves each is installed.
ROS_DEPENDENCIES = {
    "rclpy": "rclpy",
    "builtin_interfaces": "builtin_interfaces.msg",
    "std_msgs": "std_msgs.msg",
    "geometry_msgs": "geometry_msgs.msg",
    "visualization_msgs": "visualization_msgs.msg",
    "rosgraph_msgs": "rosgraph_msgs.msg",
    "fcp_gait_msgs": "fcp_gait_msgs.msg",
}


def _setup_kwargs() -> dict:
    """The keyword arguments setup.py passes to setuptools.setup(), without running it."""
    import setuptools

    captured: dict = {}
    original, cwd = setuptools.setup, os.getcwd()
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    try:
        os.chdir(ROOT)
        runpy.run_path(str(ROOT / "setup.py"), run_name="__main__")
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return captured


SETUP = _setup_kwargs()
CONSOLE_SCRIPTS = SETUP["entry_points"]["console_scripts"]


def _name(requirement: str) -> str:
    return re.split(r"[\s<>=!~;\[]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-")


def _parse(path: Path):
    from catkin_pkg.package import parse_package

    warnings: list[str] = []
    package = parse_package(str(path), warnings=warnings)
    return package, warnings


def _names(deps) -> set[str]:
    return {d.name for d in deps}


# --------------------------------------------------------------------------- package.xml

def test_top_level_package_xml():
    package, warnings = _parse(ROOT / "package.xml")
    assert warnings == []
    package.validate()
    assert package.package_format == 3
    assert package.name == "fcp_gait_ros"
    assert package.version == SETUP["version"] == "0.1.0"
    assert package.licenses == ["Apache-2.0"] and SETUP["license"] == "Apache-2.0"
    assert package.maintainers and all(m.email for m in package.maintainers)
    assert package.get_build_type() == "ament_python"
    assert SETUP["name"] == package.name


def test_interface_package_xml():
    package, warnings = _parse(ROOT / "msg_defs" / "package.xml")
    assert warnings == []
    package.validate()
    assert package.package_format == 3
    assert package.name == "fcp_gait_msgs"
    assert package.get_build_type() == "ament_cmake"
    assert {"ament_cmake", "rosidl_default_generators"} <= _names(package.buildtool_depends)
    assert "rosidl_default_runtime" in _names(package.exec_depends)
    assert {"std_msgs", "geometry_msgs", "builtin_interfaces"} <= (
        _names(package.build_depends) & _names(package.exec_depends))
    assert [g.name for g in package.member_of_groups] == ["rosidl_interface_packages"]


def test_cmakelists_lists_every_msg_file():
    cmake = (ROOT / "msg_defs" / "CMakeLists.txt").read_text()
    msgs = sorted(p.name for p in (ROOT / "msg_defs" / "msg").glob("*.msg"))
    listed = sorted(Path(m).name for m in re.findall(r'"(msg/[^"]+\.msg)"', cmake))
    assert listed == msgs
    assert "project(fcp_gait_msgs)" in cmake


def test_python_dependencies_match_setup_py():
    package, _ = _parse(ROOT / "package.xml")
    runtime = _names(package.exec_depends) | _names(package.build_export_depends)
    python_keys = runtime - set(ROS_DEPENDENCIES)
    installs = [_name(r) for r in SETUP["install_requires"]]
    unknown = [n for n in installs if n not in PIP_TO_ROSDEP]
    assert not unknown, f"add the rosdep key of {unknown} to PIP_TO_ROSDEP and package.xml"
    assert {PIP_TO_ROSDEP[n] for n in installs} == python_keys, (
        "package.xml's Python dependencies and setup.py's install_requires differ")
    assert set(ROS_DEPENDENCIES) <= _names(package.build_depends) & _names(package.exec_depends)


def test_requirements_pin_what_setup_installs():
    pinned = {}
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            assert "==" in line, f"requirements.txt: not an exact pin: {line}"
            pinned.setdefault(_name(line), line)
    missing = [n for n in map(_name, SETUP["install_requires"]) if n not in pinned]
    assert not missing, f"requirements.txt does not pin {missing}"


@pytest.mark.parametrize("package,module", sorted(ROS_DEPENDENCIES.items()))
def test_ros_dependency_installed(package, module):
    importlib.import_module(module)


# --------------------------------------------------------------------------- setup.py

def test_data_files_exist_and_are_installed():
    share = Path(sys.prefix) / "share"
    destinations = dict(SETUP["data_files"])
    assert destinations["share/ament_index/resource_index/packages"] == ["resource/fcp_gait_ros"]
    assert "package.xml" in destinations["share/fcp_gait_ros"]
    assert "config/fcp_gait.yaml" in destinations["share/fcp_gait_ros/config"]
    for destination, sources in SETUP["data_files"]:
        for source in sources:
            assert (ROOT / source).is_file(), source
            installed = share / Path(destination).relative_to("share") / Path(source).name
            assert installed.is_file(), f"{installed} missing: run scripts/setup.sh"
            assert installed.read_bytes() == (ROOT / source).read_bytes(), installed


def test_every_sub_package_is_installed():
    """A non-editable install (colcon, a wheel) gets every floor of fcp_gait_ros: each
    folder with Python files is a package (has __init__.py), and setup.py lists exactly
    those packages, without the tests."""
    folders = {p.parent for p in (ROOT / "fcp_gait_ros").rglob("*.py") if "__pycache__" not in p.parts}
    without_init = sorted(str(f.relative_to(ROOT)) for f in folders if not (f / "__init__.py").is_file())
    assert without_init == [], f"find_packages() would leave out {without_init}: add an __init__.py"
    expected = {".".join(f.relative_to(ROOT).parts) for f in folders}
    assert {"fcp_gait_ros", "fcp_gait_ros.core", "fcp_gait_ros.sim", "fcp_gait_ros.ros"} <= expected
    assert set(SETUP["packages"]) == expected


@pytest.mark.parametrize("entry", CONSOLE_SCRIPTS, ids=lambda e: e.split("=")[0].strip())
def test_console_script_target(entry):
    name, target = (s.strip() for s in entry.split("="))
    module, _, attr = target.partition(":")
    function = getattr(importlib.import_module(module), attr)
    assert callable(function), target
    installed = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="console_scripts")
                 if ep.dist is not None and ep.dist.name == "fcp_gait_ros"}
    assert installed.get(name) == target, (
        f"the installed entry point {name} is {installed.get(name)!r}: run scripts/setup.sh")
