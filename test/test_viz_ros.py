"""The robot in the tools ROS users have, through the running graph:

* a bag recorded with ``fcp-launch --record`` holds ``/robot_description`` (the URDF),
  ``/tf_static``, ``/tf``, ``/joint_states`` and ``/fcp/head/imu``, read with rosbags (an
  outside reader): every link has a transform at every published tick, with the URDF's
  parent, and the joint names are the URDF's moving joints;
* ``fcp-launch --foxglove PORT``: a client speaking the Foxglove WebSocket protocol
  (``foxglove.sdk.v1``, the protocol once named ``foxglove.websocket.v1``; websocket-client)
  connects, sees the channels advertised with their ROS 2 schemas, subscribes to ``/tf``,
  ``/fcp/markers`` and
  ``/robot_description`` and receives messages that decode (rclpy's deserializer).
"""
from __future__ import annotations

import json
import socket
import struct
import time
import xml.etree.ElementTree as ET
from collections import defaultdict

import pytest

pytestmark = pytest.mark.ros

TICKS = 40
#: the Foxglove WebSocket protocol's subprotocol name in foxglove-sdk's server: the same
#: protocol as ``foxglove.websocket.v1`` under its new name (the server accepts only this one)
SUBPROTOCOL = "foxglove.sdk.v1"


@pytest.fixture(scope="module")
def bag(mprocs, tmp_path_factory):
    from rosproc import LOCKSTEP_ARGS
    tmp = tmp_path_factory.mktemp("viz-bag")
    path = tmp / "run.mcap"
    launcher = mprocs.start_module("fcp_gait_ros.launch.cli", "--layout", "single-process", "--duration",
                                   TICKS * 0.01, "--run-dir", tmp / "run", "--record", path, "--quiet",
                                   *LOCKSTEP_ARGS, name="launch-record", timeout=170)
    assert launcher.wait(170) == 0, launcher.output()
    return path


def _read(path) -> dict[str, list]:
    """topic -> [(log time ns, decoded message)] with rosbags' own types from the bag."""
    from rosbags.highlevel import AnyReader
    out = defaultdict(list)
    with AnyReader([path]) as reader:
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, reader.deserialize(raw, conn.msgtype), conn.msgtype))
    return out


def test_bag_holds_the_robot(bag):
    msgs = _read(bag)
    (_, description, kind), = msgs["/robot_description"]
    assert kind == "std_msgs/msg/String"
    urdf = ET.fromstring(description.data)
    links = [link.get("name") for link in urdf.iter("link")]
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in urdf.iter("joint")}
    moving = [j.get("name") for j in urdf.iter("joint") if j.get("type") != "fixed"]
    (_, static, kind), = msgs["/tf_static"]
    assert kind == "tf2_msgs/msg/TFMessage"
    static_children = {t.child_frame_id for t in static.transforms}
    assert static_children == {n for n in links if n.endswith("_tip")}
    tf = msgs["/tf"]
    assert len(tf) == TICKS // 10                    # sim.tf_publish_period_ticks = 10
    for _t_ns, msg, kind in tf:
        assert kind == "tf2_msgs/msg/TFMessage"
        stamps = {(t.header.stamp.sec, t.header.stamp.nanosec) for t in msg.transforms}
        assert len(stamps) == 1                      # one tick per message
        children = [t.child_frame_id for t in msg.transforms]
        # every link has a transform at every published tick: the moving ones here, the tips latched
        assert sorted(children + sorted(static_children)) == sorted(links)
        for t in msg.transforms:
            assert t.header.frame_id == parent_of.get(t.child_frame_id, "odom"), t.child_frame_id
    for t in static.transforms:
        assert t.header.frame_id == parent_of[t.child_frame_id]
    joints = msgs["/joint_states"]
    assert len(joints) == TICKS // 10
    for _, msg, _ in joints:
        assert sorted(msg.name) == sorted(moving)
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == len(moving)
    imu = msgs["/fcp/head/imu"]
    assert len(imu) == TICKS // 5
    assert all(m.header.frame_id == "trunk_1" for _, m, _ in imu)
    # the head IMU's orientation is the head trunk's (the first pose of /fcp/trunk_poses, same tick)
    poses = {(m.header.stamp.sec, m.header.stamp.nanosec): m.poses[0].orientation for _, m, _ in msgs["/fcp/trunk_poses"]}
    matched = 0
    for _, m, _ in imu:
        key = (m.header.stamp.sec, m.header.stamp.nanosec)
        if key in poses:
            q = poses[key]
            assert (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) == (q.x, q.y, q.z, q.w)
            matched += 1
    assert matched == TICKS // 5


# --------------------------------------------------------------------------- live view

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _connect(port: int, deadline: float):
    import websocket
    while True:
        try:
            return websocket.create_connection(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                               timeout=5)
        except (ConnectionRefusedError, OSError, websocket.WebSocketException):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_foxglove_live_view(procs, tmp_path):
    import websocket
    from rclpy.serialization import deserialize_message
    from rosproc import LOCKSTEP_ARGS
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray
    port = _free_port()
    launcher = procs.start_module("fcp_gait_ros.launch.cli", "--layout", "single-process", "--realtime",
                                  "--duration", 20, "--run-dir", tmp_path / "run", "--foxglove", port, "--quiet",
                                  *LOCKSTEP_ARGS, name="launch-foxglove", timeout=170)
    launcher.wait_for_output(f"ws://localhost:{port}", timeout=120)
    ws = _connect(port, time.monotonic() + 30)
    try:
        assert ws.subprotocol == SUBPROTOCOL
        channels, info = {}, None
        end = time.monotonic() + 20
        while time.monotonic() < end and not {"/tf", "/fcp/markers", "/robot_description"} <= set(channels):
            op, data = ws.recv_data()
            if op != websocket.ABNF.OPCODE_TEXT:
                continue
            msg = json.loads(data)
            if msg["op"] == "serverInfo":
                info = msg
            elif msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        assert info is not None and "time" in info.get("capabilities", [])
        for topic, kind in (("/tf", "tf2_msgs/msg/TFMessage"), ("/fcp/markers", "visualization_msgs/msg/MarkerArray"),
                            ("/robot_description", "std_msgs/msg/String")):
            assert channels[topic]["encoding"] == "cdr"
            assert channels[topic]["schemaName"] == kind
            assert channels[topic]["schemaEncoding"] == "ros2msg"
        assert channels["/tf"]["schema"].startswith("geometry_msgs/TransformStamped[] transforms")
        subs = {1: ("/tf", TFMessage), 2: ("/fcp/markers", MarkerArray), 3: ("/robot_description", String)}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": channels[topic]["id"]} for sid, (topic, _) in subs.items()]}))
        got = defaultdict(list)
        end = time.monotonic() + 60
        while time.monotonic() < end and not (len(got[1]) >= 3 and got[2] and got[3]):
            op, data = ws.recv_data()
            if op != websocket.ABNF.OPCODE_BINARY or data[0] != 0x01:      # 0x01: message data
                continue
            sid, log_time = struct.unpack_from("<IQ", data, 1)
            topic, cls = subs[sid]
            got[sid].append((log_time, deserialize_message(bytes(data[13:]), cls)))
    finally:
        ws.close()
    assert len(got[1]) >= 3, dict(got)
    tf_msgs = [m for _, m in got[1]]
    assert all(len(m.transforms) == 79 for m in tf_msgs)
    assert tf_msgs[0].transforms[0].header.frame_id == "odom" and tf_msgs[0].transforms[0].child_frame_id == "trunk_1"
    # log times are sim time, in step with the stamps (the TF of tick k goes out at tick k)
    for log_time, m in got[1]:
        stamp = m.transforms[0].header.stamp
        assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec
    assert got[2][0][1].markers and got[2][0][1].markers[0].header.frame_id == "odom"
    # the URDF, latched: sent to a client that subscribes after it was published
    urdf = got[3][0][1].data
    assert ET.fromstring(urdf).get("name") == "fcp_centipede"
    assert launcher.stop() is not None
