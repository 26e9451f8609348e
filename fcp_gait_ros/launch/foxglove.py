"""``fcp-launch --foxglove [PORT]``: the running graph's topics, live, over the Foxglove
WebSocket protocol (the ``foxglove-sdk`` package's server), so that Foxglove's "Open
connection" (``ws://localhost:8765``) shows the robot walking (docs/visualisation.md).

:class:`FoxgloveBridge` is an rclpy node (``/fcp/foxglove_bridge``) in the launcher's
process.  For each topic of :data:`BRIDGED_TOPICS` it advertises a channel with the ROS 2
schema (``ros2msg``: the message definition as rosbag2 writes it, bag/schema.py) and
message encoding ``cdr``, subscribes to the ROS topic with ``raw=True`` and hands the
serialized bytes on untouched -- nothing is decoded.  Log times are sim time (the latest
``/clock``), which the server also broadcasts (capability ``time``), so the timeline is the
simulation's.  The latched topics (``/robot_description``, ``/tf_static``) are sent again
whenever a client subscribes to them, as a transient-local ROS subscription would get them.

The bridge subscribes to viewer topics only (robot state, markers, poses, steering,
statuses) and one leg topic, L1's position (for psi*): not the other per-tick leg topics,
so the lockstep is not slowed down.  The
server listens on 127.0.0.1 unless ``--network`` (then 0.0.0.0).
"""
from __future__ import annotations

import json
import struct
import threading

import foxglove
import foxglove.layouts as fl
from foxglove.websocket import Capability
from rclpy.node import Node

from fcp_gait_ros.bag.schema import get_message_class, message_definition
from fcp_gait_ros.core.frames import Side
from fcp_gait_ros.ros.topics import (
    CLOCK,
    HEAD_IMU,
    JOINT_STATES,
    MARKERS,
    NAMESPACE,
    ODOM_FRAME,
    OPERATOR_STATUS,
    ROBOT_DESCRIPTION,
    SIM_STATUS,
    STEERING,
    TELEOP,
    TF,
    TF_STATIC,
    TRUNK_POSES,
    latched_qos,
    leg_topic,
    qos,
)

__all__ = ["FoxgloveBridge", "BRIDGED_TOPICS", "LATCHED_TOPICS", "DEFAULT_PORT"]

DEFAULT_PORT = 8765
#: the first left leg's LegCommand: it carries psi*, the desired heading (heading tracking),
#: with either sim.fore_position
HEADING_REFERENCE_TOPIC = leg_topic(1, Side.LEFT, "command")
#: topic -> ROS 2 type of every topic the bridge serves.
BRIDGED_TOPICS = {
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    HEAD_IMU: "sensor_msgs/msg/Imu",
    MARKERS: "visualization_msgs/msg/MarkerArray",
    TRUNK_POSES: "geometry_msgs/msg/PoseArray",
    STEERING: "fcp_gait_msgs/msg/SteeringCommand",
    TELEOP: "std_msgs/msg/String",
    OPERATOR_STATUS: "std_msgs/msg/String",
    SIM_STATUS: "std_msgs/msg/String",
    CLOCK: "rosgraph_msgs/msg/Clock",
    HEADING_REFERENCE_TOPIC: "fcp_gait_msgs/msg/LegCommand",
}
LATCHED_TOPICS = (ROBOT_DESCRIPTION, TF_STATIC)
#: the server's time goes out every this many /clock messages (10 Hz at 100 ticks/s)
TIME_BROADCAST_PERIOD = 10
_STAMP = struct.Struct("<iI")


class _Listener:
    """Server callbacks (from the server's thread): note the latched channels a client
    subscribed to; the node re-sends them from its own thread."""

    def __init__(self, latched_ids: set[int]):
        self.latched_ids = latched_ids
        self.pending: set[int] = set()
        self.lock = threading.Lock()
        self.subscriptions = 0

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscriptions += 1
            if channel.id in self.latched_ids:
                self.pending.add(channel.id)

    def take(self) -> set[int]:
        with self.lock:
            out, self.pending = self.pending, set()
        return out


class FoxgloveBridge:
    """The bridge node and its WebSocket server; :meth:`close` stops both."""

    def __init__(self, context, port: int = DEFAULT_PORT, host: str = "127.0.0.1"):
        self.node = node = Node("foxglove_bridge", namespace=NAMESPACE, context=context,
                                start_parameter_services=False)
        self.fox = foxglove.Context()
        self.channels: dict[str, foxglove.Channel] = {}
        for topic, type_name in BRIDGED_TOPICS.items():
            schema = foxglove.Schema(name=type_name, encoding="ros2msg",
                                     data=message_definition(type_name).encode())
            self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                    context=self.fox)
        self._latched: dict[int, tuple[str, bytes]] = {}
        self.listener = _Listener({self.channels[t].id() for t in LATCHED_TOPICS})
        self.server = foxglove.start_server(name="fcp_gait_ros", host=host, port=port, context=self.fox,
                                            capabilities=[Capability.Time], server_listener=self.listener)
        self.port = self.server.port
        self.sim_now_ns = 0
        self._clocks = 0
        self.forwarded = 0
        self.subs = []
        for topic, type_name in BRIDGED_TOPICS.items():
            profile = latched_qos() if topic in LATCHED_TOPICS else qos()
            self.subs.append(node.create_subscription(get_message_class(type_name), topic,
                                                      self._callback(topic), profile, raw=True))
        self._timer = node.create_timer(0.1, self._resend_latched)

    @property
    def url(self) -> str:
        return f"ws://localhost:{self.port}"

    def _callback(self, topic: str):
        channel = self.channels[topic]
        latched = topic in LATCHED_TOPICS
        is_clock = topic == CLOCK

        def callback(data: bytes) -> None:
            if is_clock and len(data) >= 12:
                sec, nsec = _STAMP.unpack_from(data, 4)
                self.sim_now_ns = sec * 1_000_000_000 + nsec
                self._clocks += 1
                if self._clocks % TIME_BROADCAST_PERIOD == 1:
                    self.server.broadcast_time(self.sim_now_ns)
            if latched:
                self._latched[channel.id()] = (topic, data)
            channel.log(data, log_time=self.sim_now_ns)
            self.forwarded += 1
        return callback

    def _resend_latched(self) -> None:
        for cid in self.listener.take():
            item = self._latched.get(cid)
            if item is not None:
                self.channels[item[0]].log(item[1], log_time=self.sim_now_ns)

    def close(self) -> None:
        try:
            self.server.stop()
        finally:
            self.node.destroy_node()


def bridge_or_error(context, port: int, network: bool) -> tuple[FoxgloveBridge | None, str | None]:
    """(bridge, None) or (None, one line saying why the server could not start)."""
    try:
        return FoxgloveBridge(context, port, "0.0.0.0" if network else "127.0.0.1"), None
    except Exception as exc:   # noqa: BLE001 - e.g. the port is taken: one line, not a traceback
        return None, f"--foxglove {port}: the Foxglove server did not start: {' '.join(str(exc).split())}"


# --------------------------------------------------------------------------- the layout

def layout():
    """The shipped Foxglove layout (docs/foxglove/fcp_gait.json): the 3D panel on ``odom``
    following the head trunk, with the robot model (the URDF of ``/robot_description``,
    moved by ``/tf``) and the markers (contact points in green); a plot of the head's
    heading (yaw of the head IMU's orientation, degrees) and of the desired heading psi*
    that the first legs track (L1's ForeLegPosition); the steering command of the first
    legs over time and the operator's status (the command in force)."""
    three_d = fl.ThreeDeePanel(
        title="robot (odom)",
        config=fl.ThreeDeeConfig(
            fixed_frame=ODOM_FRAME, follow_tf="trunk_1", follow_mode="follow-position",
            camera_state=fl.ThreeDeeCameraState(distance=6.0, perspective=True, phi=55.0, theta_offset=-35.0,
                                                target_offset=(0.0, 0.0, 0.0), fovy=45.0, near=0.01, far=500.0),
            topics={ROBOT_DESCRIPTION: fl.BaseRendererUrdfTopicSettings(visible=True, control_mode="transforms"),
                    MARKERS: fl.BaseRendererRosMarkerTopicSettings(visible=True),
                    TRUNK_POSES: fl.BaseRendererPosesTopicSettings(visible=False)}))
    heading = fl.PlotPanel(
        title="head heading [deg]",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value=f"{HEAD_IMU}.orientation.@rpy.yaw.@degrees",
                                                  label="head heading (IMU yaw)", enabled=True),
                                    fl.PlotSeries(value=f"{HEADING_REFERENCE_TOPIC}.heading_reference.@degrees",
                                                  label="desired heading psi* (L1)", enabled=True)],
                             show_legend=True, x_axis_val="timestamp"))
    steering = fl.StateTransitionsPanel(
        title="commands",
        config=fl.StateTransitionsConfig(paths=[
            fl.StateTransitionsSeries(value=f"{STEERING}.command", label="steering command (first legs)"),
            fl.StateTransitionsSeries(value=f"{STEERING}.allocation", label="allocation mode")]))
    status = fl.RawMessagesPanel(title="operator status", config=fl.RawMessagesConfig(topic_path=f"{OPERATOR_STATUS}.data"))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=heading), fl.SplitItem(proportion=1, content=steering),
        fl.SplitItem(proportion=1, content=status)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=right)]))


def layout_json() -> str:
    """The layout as the JSON text of docs/foxglove/fcp_gait.json (indented, newline-terminated)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":   # python -m fcp_gait_ros.launch.foxglove > docs/foxglove/fcp_gait.json
    import sys
    sys.stdout.write(layout_json())
