"""Names, QoS and the expected shape of the node graph (docs/graph.md).

One place for every topic name, node name and edge of the graph: the nodes create their
endpoints from it, the launcher waits for it, ``fcp-graph-check`` asserts it.
Importing this module does not import rclpy (only :func:`qos` does).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fcp_gait_ros.core.frames import Side, leg_name
from fcp_gait_ros.core.lockstep import leg_ids

__all__ = ["NAMESPACE", "SIM_NODE", "OPERATOR_NODE", "STEERING", "TELEOP", "CMD_VEL",
           "OPERATOR_STATUS", "CLOCK", "TRUNK_POSES", "MARKERS", "SIM_START", "SIM_STATUS",
           "READY", "REJECTIONS", "OPERATOR_COMMAND", "FAULTS", "QOS_DEPTH", "leg_topic", "leg_node_name",
           "leg_fqn", "parse_leg_name", "on_change_qos", "clock_qos",
           "NodeSpec", "graph_spec", "qos", "ready_qos", "latched_qos", "ODOM_FRAME", "TF", "TF_STATIC",
           "ROBOT_DESCRIPTION", "JOINT_STATES", "HEAD_IMU", "ROBOT_STATE_TOPICS"]

NAMESPACE = "/fcp"
SIM_NODE = "simulator"
OPERATOR_NODE = "operator"
ODOM_FRAME = "odom"

STEERING = "/fcp/steering"              # fcp_gait_msgs/SteeringCommand, operator -> first legs
TELEOP = "/fcp/teleop"                  # std_msgs/String, user/launcher -> operator
CMD_VEL = "/cmd_vel"                    # geometry_msgs/Twist, user -> operator
OPERATOR_STATUS = "/fcp/operator/status"  # std_msgs/String (JSON)
CLOCK = "/clock"                        # rosgraph_msgs/Clock, simulator -> operator, launcher
TRUNK_POSES = "/fcp/trunk_poses"        # geometry_msgs/PoseArray, frame odom
MARKERS = "/fcp/markers"                # visualization_msgs/MarkerArray
SIM_START = "/fcp/simulator/start"      # std_msgs/Empty, launcher -> simulator: first tick
SIM_STATUS = "/fcp/simulator/status"    # std_msgs/String (JSON): waiting / running / finished
READY = "/fcp/ready"                    # std_msgs/String, transient local: "a node's edges are matched"
REJECTIONS = "/fcp/rejections"          # std_msgs/String (JSON): a node's counts of refused messages
OPERATOR_COMMAND = "/fcp/operator/command"  # std_msgs/String (JSON), transient local: the command in force
FAULTS = "/fcp/faults"                  # std_msgs/String (JSON): the launcher's notice of a node that exited
# the robot as ROS tools know it (docs/visualisation.md): simulator -> viewers, recorder
TF = "/tf"                              # tf2_msgs/TFMessage: odom -> trunk_1, every moving joint
TF_STATIC = "/tf_static"                # tf2_msgs/TFMessage, transient local: the fixed joints (tips)
ROBOT_DESCRIPTION = "/robot_description"  # std_msgs/String, transient local: the URDF
JOINT_STATES = "/joint_states"          # sensor_msgs/JointState: every moving joint
HEAD_IMU = "/fcp/head/imu"              # sensor_msgs/Imu: the head trunk (frame trunk_1)
ROBOT_STATE_TOPICS = (TF, TF_STATIC, ROBOT_DESCRIPTION, JOINT_STATES, HEAD_IMU)

#: Keep-last depth of every topic.  In lockstep no publisher runs more than about two
#: ticks ahead of a subscriber, so 10 never drops a message of the protocol.
QOS_DEPTH = 10

LEG_TOPICS = ("state", "command", "position", "contact", "in_mode_4")


def leg_node_name(segment: int, side: Side) -> str:
    """``leg_L3``."""
    return leg_name(segment, side)


def leg_fqn(segment: int, side: Side) -> str:
    """``/fcp/leg_L3``."""
    return f"{NAMESPACE}/{leg_name(segment, side)}"


def leg_topic(segment: int, side: Side, what: str) -> str:
    """``/fcp/leg_L3/state`` etc. (``what`` in state, command, position, contact, in_mode_4)."""
    if what not in LEG_TOPICS:
        raise ValueError(f"unknown leg topic {what!r}")
    return f"{NAMESPACE}/{leg_name(segment, side)}/{what}"


def parse_leg_name(text: str, segments: int | None = None) -> tuple[int, Side]:
    """``L3``, ``leg_L3`` or ``/fcp/leg_L3`` -> (3, Side.LEFT); ValueError otherwise."""
    name = text.strip().rsplit("/", 1)[-1]
    if name.startswith("leg_"):
        name = name[4:]
    if len(name) < 2 or name[0].upper() not in ("L", "R") or not name[1:].isdigit():
        raise ValueError(f"not a leg name: {text!r} (expected e.g. L3, leg_R10)")
    segment = int(name[1:])
    if segment < 1 or (segments is not None and segment > segments):
        raise ValueError(f"leg {text!r}: segment must be in 1..{segments}")
    return segment, Side(name[0].upper())


@dataclass
class NodeSpec:
    """What one node of the graph subscribes to and publishes (topic -> number of
    nodes on the other end that the lockstep protocol needs)."""
    fqn: str
    role: str                                   # sim | operator | leg
    subscriptions: dict[str, int] = field(default_factory=dict)
    publications: dict[str, int] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.fqn.rsplit("/", 1)[-1]


def graph_spec(segments: int, position_in_command: bool = True) -> dict[str, NodeSpec]:
    """The decentralised graph of N segments: fqn -> NodeSpec.

    Leg (i, s) subscribes to its own state, to (i-1, s)'s command, for the position it
    carries (i > 1; without ``position_in_command`` -- ``sim.fore_position: topic`` --
    to (i-1, s)'s position), to (i+1, s)'s contact (i < N), to (i, other)'s in_mode_4
    and, for i = 1, to the steering; it publishes its command (read by the simulator and,
    i < N, by the rear leg), its position (i < N, only without ``position_in_command``),
    its contact (i > 1: someone in front reads it) and its in_mode_4.  The counts on the
    publications are the subscribers the protocol needs (a recorder or a viewer may add
    more).
    """
    n = segments
    fore = "command" if position_in_command else "position"
    spec: dict[str, NodeSpec] = {}
    legs = leg_ids(n)
    for i, s in legs:
        subs = {leg_topic(i, s, "state"): 1, leg_topic(i, s.other, "in_mode_4"): 1}
        pubs = {leg_topic(i, s, "command"): 1, leg_topic(i, s, "in_mode_4"): 1}
        if i > 1:
            subs[leg_topic(i - 1, s, fore)] = 1
            pubs[leg_topic(i, s, "contact")] = 1
        if i < n:
            subs[leg_topic(i + 1, s, "contact")] = 1
            if position_in_command:
                pubs[leg_topic(i, s, "command")] = 2
            else:
                pubs[leg_topic(i, s, "position")] = 1
        if i == 1:
            subs[STEERING] = 1
        spec[leg_fqn(i, s)] = NodeSpec(leg_fqn(i, s), "leg", subs, pubs)
    sim_pubs = {CLOCK: 1, TRUNK_POSES: 0, MARKERS: 0, SIM_STATUS: 0}
    sim_pubs.update({topic: 0 for topic in ROBOT_STATE_TOPICS})
    sim_pubs.update({leg_topic(i, s, "state"): 1 for i, s in legs})
    sim_subs = {leg_topic(i, s, "command"): 1 for i, s in legs}
    sim_subs[SIM_START] = 0
    spec[f"{NAMESPACE}/{SIM_NODE}"] = NodeSpec(f"{NAMESPACE}/{SIM_NODE}", "sim", sim_subs, sim_pubs)
    spec[f"{NAMESPACE}/{OPERATOR_NODE}"] = NodeSpec(
        f"{NAMESPACE}/{OPERATOR_NODE}", "operator",
        {TELEOP: 0, CMD_VEL: 0, CLOCK: 1}, {STEERING: 2, OPERATOR_STATUS: 0})
    return spec


def _reliable_keep_last(depth: int, transient_local: bool):
    """The graph's QoS profiles: reliable, keep last ``depth``, volatile or transient local."""
    # rclpy only here: bag/, report/ and the direct launcher import this module without ROS
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                      else DurabilityPolicy.VOLATILE)


def qos():
    """The QoS of every topic of the graph: reliable, keep last QOS_DEPTH, volatile."""
    return _reliable_keep_last(QOS_DEPTH, transient_local=False)


def on_change_qos():
    """A leg's contact and in_mode_4 topics (published on change, docs/graph.md "Messages
    on change"): as :func:`qos`, but transient local, so a restarted leg receives its
    neighbours' latest Contact and In-Mode-4 at once, which may have been sent long before.
    (A volatile subscriber, e.g. a recorder, matches it too.)"""
    return _reliable_keep_last(QOS_DEPTH, transient_local=True)


def clock_qos():
    """/clock: as :func:`qos`, but transient local.  The simulator starts once one
    reader of /clock is matched, and that may be the launcher's: an operator whose
    volatile reader the simulator matched a moment later lost tick 0, sent no steering
    of tick 0, and the first legs went on after their deadline without it -- a run
    unlike the direct layout's (seen once in 31 processes-layout runs of the fault
    families on 2 cores).  A transient-local reader (the operator's) receives the ticks
    published before it was matched; a volatile one (the launcher's) matches this
    profile too and receives none."""
    return _reliable_keep_last(QOS_DEPTH, transient_local=True)


def ready_qos(depth: int = 1):
    """/fcp/ready: reliable, transient local (a late launcher still hears every node).

    Publishers keep their one message; a subscriber needs a depth of at least the number
    of nodes (one history for the whole topic: with depth 1 a burst of announcements
    would keep only the last one)."""
    return _reliable_keep_last(depth, transient_local=True)


def latched_qos():
    """/tf_static and /robot_description: reliable, keep last 1, transient local (a
    viewer or recorder that joins later still receives the one message), as
    robot_state_publisher offers them."""
    return _reliable_keep_last(1, transient_local=True)
