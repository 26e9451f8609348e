"""The Fast DDS profile of a run on this host (fcp_gait_ros/launch/faults.py,
transport_env): UDPv4 on 127.0.0.1 only -- no socket on another interface
(test_faults_netns.py checks the sockets of a running graph) and no shared-memory
transport, which a node killed with SIGKILL can leave locked for its neighbours."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from fcp_gait_ros.launch.faults import PROFILE_VARIABLES, transport_env

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_of_a_run_on_this_host_is_udp_on_the_loopback_and_nothing_else(tmp_path):
    env = transport_env(tmp_path, network=False, environ={})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    paths = {env[v] for v in PROFILE_VARIABLES}
    assert len(paths) == 1
    root = ET.parse(paths.pop()).getroot()          # well-formed XML (Fast DDS parses it leniently)
    descriptors = root.findall("f:transport_descriptors/f:transport_descriptor", NS)
    assert [d.findtext("f:type", namespaces=NS) for d in descriptors] == ["UDPv4"]
    assert [a.text for a in descriptors[0].findall("f:interfaceWhiteList/f:address", NS)] == ["127.0.0.1"]
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    used = [t.text for t in participant.findall("f:rtps/f:userTransports/f:transport_id", NS)]
    assert used == [descriptors[0].findtext("f:transport_id", namespaces=NS)]
    assert participant.findtext("f:rtps/f:useBuiltinTransports", namespaces=NS) == "false"


def test_a_profile_of_the_users_own_and_the_network_option_get_none_of_ours(tmp_path):
    own = transport_env(tmp_path / "a", network=False, environ={PROFILE_VARIABLES[0]: "/etc/mine.xml"})
    assert own == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert transport_env(tmp_path / "b", network=True, environ={}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
