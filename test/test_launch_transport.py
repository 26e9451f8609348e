"""The Fast DDS profile of a run (fcp_gait_ros/launch/faults.py, transport_env): on this
host UDPv4 on 127.0.0.1 only -- no socket on another interface (test_faults_netns.py
checks the sockets of a running graph) --, with ``--network`` UDPv4 on every interface;
never the shared-memory transport, which a node killed with SIGKILL can leave locked for
its neighbours."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from fcp_gait_ros.launch.faults import PROFILE_VARIABLES, transport_env
from fcp_gait_ros.ros.graph_check import DOMAIN_PROBE_S

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _profile(env: dict) -> ET.Element:
    paths = {env[v] for v in PROFILE_VARIABLES}
    assert len(paths) == 1
    return ET.parse(paths.pop()).getroot()          # well-formed XML (Fast DDS parses it leniently)


@pytest.mark.parametrize("network, scope, allowed", [(False, "SYSTEM_DEFAULT", ["127.0.0.1"]), (True, "SUBNET", [])],
                         ids=["this_host", "network"])
def test_the_profile_of_a_run_is_udp_and_nothing_else_on_the_loopback_unless_network(
        tmp_path, network, scope, allowed):
    env = transport_env(tmp_path, network=network, environ={})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == scope
    root = _profile(env)
    descriptors = root.findall("f:transport_descriptors/f:transport_descriptor", NS)
    assert [d.findtext("f:type", namespaces=NS) for d in descriptors] == ["UDPv4"]
    assert [a.text for a in descriptors[0].findall("f:interfaceWhiteList/f:address", NS)] == allowed
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    used = [t.text for t in participant.findall("f:rtps/f:userTransports/f:transport_id", NS)]
    assert used == [descriptors[0].findtext("f:transport_id", namespaces=NS)]
    assert participant.findtext("f:rtps/f:useBuiltinTransports", namespaces=NS) == "false"
    # a launcher's look for another run's nodes lasts at least two of a participant's announcements
    announcement = participant.findtext("f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement/f:sec", namespaces=NS)
    assert 0 < 2 * float(announcement) <= DOMAIN_PROBE_S


def test_each_profile_is_written_into_the_run_folders_logs_under_its_own_name(tmp_path):
    for network in (False, True):
        _profile(transport_env(tmp_path, network=network, environ={}))   # one file, well-formed
    files = sorted(p.name for p in (tmp_path / "logs").iterdir())
    assert files == ["fastdds_loopback.xml", "fastdds_network.xml"]
    assert "127.0.0.1" in (tmp_path / "logs" / "fastdds_loopback.xml").read_text()
    assert "127.0.0.1" not in (tmp_path / "logs" / "fastdds_network.xml").read_text()


@pytest.mark.parametrize("network, scope", [(False, "LOCALHOST"), (True, "SUBNET")], ids=["this_host", "network"])
def test_a_profile_of_the_users_own_gets_none_of_ours(tmp_path, network, scope):
    own = transport_env(tmp_path, network=network, environ={PROFILE_VARIABLES[0]: "/etc/mine.xml"})
    assert own == {"ROS_AUTOMATIC_DISCOVERY_RANGE": scope}
    assert not (tmp_path / "logs").exists()
