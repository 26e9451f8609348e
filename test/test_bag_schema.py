"""Schema text, type hashes and QoS YAML exactly as rosbag2 Jazzy writes them (docs/bags.md).

The expected texts are built here independently of fcp_gait_ros.bag.schema: the
dependency tree comes from the generated Python classes (``_fields_and_field_types``),
the texts from the installed .msg files, and the rule is the one of rosbag2's
``LocalMessageDefinitionSource::get_full_text`` (rosbag2 jazzy,
rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp):
root text, then each dependency once, depth-first, dependencies of a type in sorted
order, each after "\\n" + 80 '=' + "\\nMSG: pkg/Type\\n".
"""
from __future__ import annotations

import importlib
import re

import pytest

from fcp_gait_ros.bag import schema
from fcp_gait_ros.bag.errors import UnknownTypeError
from fcp_gait_ros.bag.qos import adapt_offer_to_recorded_offers, qos_profiles_from_yaml, qos_profiles_to_yaml

_PRIMITIVE = re.compile(r"^(boolean|byte|char|octet|float|double|u?int(8|16|32|64)|w?string)"
                        r"(<=\d+)?$")


def _nested(field_type: str) -> str | None:
    """'sequence<geometry_msgs/Point, 5>' / 'geometry_msgs/Point[3]' -> 'geometry_msgs/Point'."""
    t = field_type
    m = re.match(r"^sequence<(.+?)(, \d+)?>$", t)
    if m:
        t = m.group(1)
    t = re.sub(r"\[\d*\]$", "", t)
    if _PRIMITIVE.match(t):
        return None
    return t


def _class(type_name: str):
    pkg, _, name = type_name.partition("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name.split("/")[-1])


def _msg_text(type_name: str) -> str:
    pkg, name = type_name.split("/")
    path = schema.find_interface_file(pkg, "msg", name, ".msg")
    assert path is not None, type_name
    return path.read_bytes().decode()


def expected_schema(root: str) -> str:
    """rosbag2's rule (docs/bags.md, "Schema text"), from the Python classes' field types
    (independent path)."""
    seen: set[str] = set()

    def deps(t: str) -> list[str]:
        fields = _class(t)._fields_and_field_types.values()
        return sorted({d for d in (_nested(f) for f in fields) if d})

    def walk(t: str) -> str:
        out = _msg_text(t)
        for d in deps(t):
            if d not in seen:
                seen.add(d)
                out += "\n" + "=" * 80 + "\nMSG: " + d + "\n" + walk(d)
        return out
    pkg, _, name = root.split("/")
    return walk(f"{pkg}/{name}")


@pytest.mark.parametrize("type_name", [
    "geometry_msgs/msg/PoseStamped",      # Header (-> builtin_interfaces/Time) and Point
    "visualization_msgs/msg/MarkerArray",  # deep: Marker, Header, Pose, CompressedImage...
    "sensor_msgs/msg/JointState",
    "rosgraph_msgs/msg/Clock",
    "std_msgs/msg/String",
])
def test_schema_text_follows_rosbag2_rule(type_name):
    text = schema.message_definition(type_name)
    assert text == expected_schema(type_name)
    # every delimiter line is exactly 80 '=' and every type appears once
    sections = re.findall(r"^MSG: (\S+)$", text, flags=re.M)
    assert len(sections) == len(set(sections))
    for line in text.splitlines():
        if line.startswith("="):
            assert line == "=" * 80


def test_pose_stamped_schema_order_and_builtin_interfaces():
    text = schema.message_definition("geometry_msgs/msg/PoseStamped")
    assert text.startswith(_msg_text("geometry_msgs/PoseStamped"))
    assert re.findall(r"^MSG: (\S+)$", text, flags=re.M) == [
        "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
        "std_msgs/Header", "builtin_interfaces/Time"]
    # "\n" + delimiter after the root text, which ends with its own newline: a blank line
    assert "\n\n" + "=" * 80 + "\nMSG: geometry_msgs/Pose\n" in text


def test_section_order_matches_a_bag_written_by_rosbag2():
    # rosbag2 jazzy, rosbag2_cpp/test/rosbag2_cpp/bags/only_topics.mcap (written by
    # rosbag2's MCAP plugin): the schema rcl_interfaces/msg/ParameterEvent has these
    # sections, in this order.
    text = schema.message_definition("rcl_interfaces/msg/ParameterEvent")
    assert re.findall(r"^MSG: (\S+)$", text, flags=re.M) == [
        "builtin_interfaces/Time", "rcl_interfaces/Parameter", "rcl_interfaces/ParameterValue"]
    assert re.findall(r"^MSG: (\S+)$", schema.message_definition("rcl_interfaces/msg/Log"),
                      flags=re.M) == ["builtin_interfaces/Time"]


def test_project_messages_schema():
    pytest.importorskip("fcp_gait_msgs.msg")
    for name in ("LegState", "LegCommand", "SteeringCommand", "Contact", "ForeLegPosition",
                 "InMode4"):
        type_name = f"fcp_gait_msgs/msg/{name}"
        assert schema.message_definition(type_name) == expected_schema(type_name)
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", schema.topic_type_hash(type_name))
    text = schema.message_definition("fcp_gait_msgs/msg/LegState")
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    assert schema.has_header("fcp_gait_msgs/msg/LegState")


def test_schema_parses_with_mcap_ros2_and_rosbags():
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.msg import get_types_from_msg
    for type_name in ("geometry_msgs/msg/PoseStamped", "visualization_msgs/msg/MarkerArray"):
        text = schema.message_definition(type_name)
        decoders = generate_dynamic(type_name, text)
        assert type_name in decoders
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, type_name))
        assert type_name in store.types


def test_unknown_type_is_a_named_error():
    with pytest.raises(UnknownTypeError, match="not installed"):
        schema.message_definition("no_such_pkg/msg/Nothing")
    with pytest.raises(UnknownTypeError):
        schema.get_message_class("no_such_pkg/msg/Nothing")
    assert schema.topic_type_hash("no_such_pkg/msg/Nothing") == ""
    with pytest.raises(UnknownTypeError):
        schema.split_type_name("not a type")


def test_type_hash_from_installed_description():
    # RIHS01 of geometry_msgs/msg/PoseStamped in Jazzy (also what the publishers announce,
    # checked live in test_bag_ros.py)
    assert schema.topic_type_hash("geometry_msgs/msg/PoseStamped") == \
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
    assert schema.topic_type_hash("geometry_msgs/PoseStamped") == \
        schema.topic_type_hash("geometry_msgs/msg/PoseStamped")


INF = {"sec": 9223372036, "nsec": 854775807}


def test_qos_yaml_matches_rosbag2_version_9_form():
    # what DDS discovery reports for a default rclpy publisher (history unknown, depth 0,
    # infinite durations), serialized like rosbag2_storage::serialize_rclcpp_qos_vector
    offer = {"history": 3, "depth": 0, "reliability": 1, "durability": 2,
             "deadline": INF, "lifespan": INF, "liveliness": 1,
             "liveliness_lease_duration": INF, "avoid_ros_namespace_conventions": False}
    text = qos_profiles_to_yaml([offer, offer])
    one = ("- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n"
           "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
           "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
           "  liveliness: automatic\n"
           "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
           "  avoid_ros_namespace_conventions: false")
    assert text == one + "\n" + one
    assert qos_profiles_to_yaml([]) == "[]"
    back = qos_profiles_from_yaml(text)
    assert len(back) == 2 and back[0]["history"] == 3 and back[0]["durability"] == 2
    assert back[0]["deadline"] == 0x7FFFFFFFFFFFFFFF


def test_qos_yaml_reads_rosbag2_version_8_form():
    # channel metadata of /rosout in rosbag2's only_topics.mcap (metadata version 8)
    text = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n"
            "    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 10\n    nsec: 0\n"
            "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n"
            "    nsec: 854775807\n  avoid_ros_namespace_conventions: false")
    (p,) = qos_profiles_from_yaml(text)
    assert p["durability"] == 1 and p["lifespan"] == 10 * 10**9
    qos = adapt_offer_to_recorded_offers("/rosout", [p])
    assert int(qos.durability) == 1 and int(qos.history) == 1 and qos.depth == 10
    with pytest.raises(ValueError):
        qos_profiles_from_yaml("- history: 1\n  depth: [")
