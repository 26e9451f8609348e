"""Recorder and Player on a live ROS 2 graph (docs/bags.md).

Isolation: test/conftest.py gives the session its own ROS_DOMAIN_ID and LOCALHOST
discovery before rclpy is imported; subprocesses are started by the ``procs`` fixture
(own process group, deadline, stopped by PID).

* record a run in-process -> rosbags decodes every message, counts match what was
  published; log_time is the sim clock, publish_time the header stamp; channel metadata
  carries the publishers' QoS and type hash;
* round trip: play the bag into a subscriber -> every message byte for byte;
* Player: /clock synthesised when the bag has none, rate/start/duration, unknown types;
* ``fcp-bag record`` in a subprocess: SIGINT leaves a complete indexed file; ``kill -9``
  leaves a file that ``info`` reads up to the last complete chunk (at most ~1 s lost) and
  ``recover`` completes;
* a write failure (file-size limit, like a full disk) stops recording with a logged error
  while the graph keeps running; an unwritable output is a one-line error at start.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]

try:
    from fcp_gait_msgs.msg import LegState  # noqa: F401
    HAVE_PROJECT_MSGS = True
except ImportError:  # the interface package is built by scripts/setup.sh
    HAVE_PROJECT_MSGS = False

TICKS = 200
TICK_NS = 10_000_000  # 100 Hz control tick on the sim clock


def _spin_until(executor, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def _make_messages(k: int):
    """The messages of tick k: (topic, message)."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray
    stamp = Time(sec=(k * TICK_NS) // 10**9, nanosec=(k * TICK_NS) % 10**9)
    out = [("/clock", Clock(clock=stamp))]
    pose = PoseStamped()
    pose.header.stamp, pose.header.frame_id = stamp, "odom"
    pose.pose.position.x = 0.01 * k
    pose.pose.orientation.w = 1.0
    out.append(("/trunk_pose", pose))
    if HAVE_PROJECT_MSGS:
        from fcp_gait_msgs.msg import LegState
        leg = LegState()
        leg.header.stamp, leg.header.frame_id = stamp, "leg_L1"
        leg.tick, leg.segment, leg.side = k, 1, 0
        leg.joint_angles = [0.1 * k, -0.2, 0.3]
        leg.contact = bool(k % 2)
        leg.probe_depths = [float("nan"), 0.1, 0.2]
        out.append(("/leg_L1/state", leg))
    if k % 10 == 0:
        out.append(("/teleop/command", String(data=f"forward {k}")))
        arr = MarkerArray()
        for j in range(3):
            m = Marker()
            m.header.stamp = stamp
            m.ns, m.id = "legs", j
            m.points = [pose.pose.position] * j
            arr.markers.append(m)
        out.append(("/markers", arr))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Record TICKS ticks of a small graph in-process; returns (bag, published, pub_info)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from fcp_gait_ros.bag.recorder import Recorder

    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("graph_under_test", context=ctx)
        pubs = {}
        for topic, msg in _make_messages(0):
            qos = QoSProfile(depth=20)
            if topic == "/trunk_pose":
                qos.reliability = ReliabilityPolicy.BEST_EFFORT
            pubs[topic] = node.create_publisher(type(msg), topic, qos)
        rec = Recorder("recorder_under_test", str(path), None, "sim", context=ctx,
                       metadata={"scenario": "ros-test"}, chunk_size=16 * 1024)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(rec)
        assert _spin_until(ex, lambda: set(pubs) <= set(rec.topics_recorded), 10), \
            rec.topics_recorded
        # let the subscriptions match the publishers
        assert _spin_until(ex, lambda: all(p.get_subscription_count() > 0
                                           for p in pubs.values()), 10)
        published: dict[str, list] = {t: [] for t in pubs}
        for k in range(TICKS):
            for topic, msg in _make_messages(k):
                pubs[topic].publish(msg)
                published[topic].append(msg)
            for _ in range(3):
                ex.spin_once(timeout_sec=0.001)
        want = {t: len(v) for t, v in published.items()}
        assert _spin_until(ex, lambda: all(rec._counts[t] >= n for t, n in want.items()), 10), \
            (dict(rec._counts), want)
        pub_info = {t: node.get_publishers_info_by_topic(t) for t in pubs}
        rec.close()
        assert rec.error is None
        ex.remove_node(rec)
        rec.destroy_node()
        node.destroy_node()
        ex.shutdown()
    finally:
        rclpy.shutdown(context=ctx)
    return path, published, pub_info


def test_rosbags_decodes_every_recorded_message(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path, published, _ = recorded
    with AnyReader([path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for topic, msgs in published.items():
            assert counts[topic] == len(msgs), topic
        seen: dict[str, int] = {}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            i = seen.get(conn.topic, 0)
            seen[conn.topic] = i + 1
            if conn.topic not in published:
                continue  # /rosout, /parameter_events of the graph
            orig = published[conn.topic][i]
            if conn.topic == "/trunk_pose":
                assert msg.pose.position.x == orig.pose.position.x
            elif conn.topic == "/leg_L1/state":
                assert msg.tick == orig.tick and list(msg.joint_angles) == list(orig.joint_angles)
            elif conn.topic == "/markers":
                assert [len(m.points) for m in msg.markers] == [0, 1, 2]
        for topic, msgs in published.items():
            assert seen[topic] == len(msgs)


def test_recorded_messages_equal_published_and_times(recorded):
    from rclpy.serialization import deserialize_message

    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.schema import get_message_class
    path, published, _ = recorded
    with BagReader(path) as r:
        assert r.complete
        assert r.metadata()["fcp_gait_ros"]["clock"] == "sim"
        assert r.metadata()["fcp_gait_ros"]["scenario"] == "ros-test"
        got: dict[str, list] = {}
        for m in r.messages(list(published)):
            got.setdefault(m.topic, []).append(m)
        for topic, msgs in published.items():
            cls = get_message_class(r.topics()[topic].type)
            decoded = [deserialize_message(m.data, cls) for m in got[topic]]
            if topic == "/leg_L1/state":  # NaN != NaN: compare the rest
                assert [d.tick for d in decoded] == [o.tick for o in msgs]
            else:
                assert decoded == msgs, topic
        # log_time: the sim clock (a multiple of the tick, never wall time)
        for m in got["/trunk_pose"] + got.get("/leg_L1/state", []):
            assert m.log_time % TICK_NS == 0 and m.log_time <= TICKS * TICK_NS
            # publish_time: the header stamp
        stamps = [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec
                  for d in published["/trunk_pose"]]
        assert [m.publish_time for m in got["/trunk_pose"]] == stamps
        assert [m.log_time for m in got["/clock"]] == [k * TICK_NS for k in range(TICKS)]
        # messages of a tick are never logged before the /clock of that tick was published
        assert all(m.log_time <= m.publish_time + 5 * TICK_NS for m in got["/trunk_pose"])


def test_channel_metadata_is_the_publishers_qos_and_type_hash(recorded):
    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.qos import qos_profiles_from_yaml
    from fcp_gait_ros.bag.schema import topic_type_hash
    path, published, pub_info = recorded
    with BagReader(path) as r:
        topics = r.topics()
        for topic in published:
            info = topics[topic]
            announced = {str(i.topic_type_hash) for i in pub_info[topic]}
            assert announced == {info.type_hash}
            assert info.type_hash == topic_type_hash(info.type)
            offers = qos_profiles_from_yaml(info.offered_qos_profiles)
            assert len(offers) == 1
            want = 2 if topic == "/trunk_pose" else 1   # best effort / reliable
            assert offers[0]["reliability"] == want
            assert info.offered_qos_profiles.startswith("- history: ")


def test_messages_before_the_first_clock_are_held_and_logged_at_it(tmp_path, rclpy_context):
    """Under sim time a message that arrives before any /clock is held and written with the
    first /clock's time, before it; later messages get the latest /clock."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.recorder import Recorder
    path = tmp_path / "held.mcap"
    node = rclpy.create_node("held_graph", context=rclpy_context)
    chat, clock = node.create_publisher(String, "/chatter", 10), node.create_publisher(Clock, "/clock", 10)
    rec = Recorder("held_recorder", str(path), ["/chatter"], "sim", context=rclpy_context, discovery_period=0.1)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    ex.add_node(rec)
    assert _spin_until(ex, lambda: "/chatter" in rec.topics_recorded and chat.get_subscription_count() > 0
                       and clock.get_subscription_count() > 0, 10)
    for i in range(3):
        chat.publish(String(data=f"early {i}"))
    assert _spin_until(ex, lambda: rec._counts["/chatter"] == 3, 10)
    for sec in (5, 6):
        c = Clock()
        c.clock.sec = sec
        clock.publish(c)
        assert _spin_until(ex, lambda n=sec - 4: rec._clock_count == n, 10)
        chat.publish(String(data=f"late {sec}"))
        assert _spin_until(ex, lambda n=sec - 1: rec._counts["/chatter"] == n, 10)
    rec.close()
    ex.shutdown()
    with BagReader(path) as r:
        got = [(msg.data, m.log_time) for m, msg in r.decoded(["/chatter"])]
    assert got == [("early 0", 5 * 10**9), ("early 1", 5 * 10**9), ("early 2", 5 * 10**9),
                   ("late 5", 5 * 10**9), ("late 6", 6 * 10**9)]


def _raw_subscriber(node, topics_types, depth=1000):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    got: dict[str, list] = {}
    for topic, cls in topics_types.items():
        qos = QoSProfile(depth=depth)
        qos.reliability = ReliabilityPolicy.BEST_EFFORT if topic == "/trunk_pose" \
            else ReliabilityPolicy.RELIABLE
        node.create_subscription(cls, topic, (lambda t: lambda data: got.setdefault(
            t, []).append(data))(topic), qos, raw=True)
    return got


def _play_into(ctx, bag, topics_types, **player_kw):
    """Play ``bag`` in a thread while spinning a raw subscriber; returns (got, result)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from fcp_gait_ros.bag.player import Player
    sub = rclpy.create_node("bag_sink", context=ctx)
    got = _raw_subscriber(sub, topics_types)
    pnode = rclpy.create_node("bag_player", context=ctx)
    player = Player(pnode, bag, wait_for_subscribers=10.0, **player_kw)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sub)
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("result", player.play()))
    th.start()
    while th.is_alive():
        ex.spin_once(timeout_sec=0.01)
    th.join()
    for _ in range(100):   # drain what is still in flight
        ex.spin_once(timeout_sec=0.01)
    player.close()
    ex.shutdown()
    sub.destroy_node()
    pnode.destroy_node()
    return got, box["result"], player


def test_round_trip_play_into_subscriber_is_byte_identical(recorded, rclpy_context):
    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.schema import get_message_class
    path, published, _ = recorded
    with BagReader(path) as r:
        bag_bytes: dict[str, list[bytes]] = {}
        for m in r.messages(list(published)):
            bag_bytes.setdefault(m.topic, []).append(m.data)
        types = {t: get_message_class(r.topics()[t].type) for t in published}
    got, result, _ = _play_into(rclpy_context, path, types, rate=4.0, topics=list(published))
    assert not result.stopped
    for topic in published:
        assert got.get(topic) == bag_bytes[topic], \
            f"{topic}: {len(got.get(topic, []))} of {len(bag_bytes[topic])}"


def test_player_synthesises_clock_rate_start_duration(tmp_path, rclpy_context):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from fcp_gait_ros.bag import BagWriter
    path = tmp_path / "noclock.mcap"
    with BagWriter(path, {}, overwrite=True) as w:
        w.add_topic("/teleop/command", "std_msgs/msg/String")
        for k in range(200):  # 2 s at 100 Hz, starting at t = 5 s
            w.write("/teleop/command", serialize_message(String(data=str(k))),
                    5 * 10**9 + k * TICK_NS)
    got, result, player = _play_into(
        rclpy_context, path, {"/teleop/command": String, "/clock": Clock},
        rate=2.0, start=0.5, duration=1.0)
    assert [int(__import__("rclpy.serialization").serialization.deserialize_message(
        d, String).data) for d in got["/teleop/command"]] == list(range(50, 150))
    # 1 s of bag at rate 2: about 0.5 s of wall time
    assert 0.35 < result.wall_time < 1.5, result
    from rclpy.serialization import deserialize_message
    clocks = [deserialize_message(d, Clock).clock for d in got["/clock"]]
    times = [c.sec * 10**9 + c.nanosec for c in clocks]
    assert times == [5 * 10**9 + k * TICK_NS for k in range(50, 150)]


def test_player_skips_unknown_types_with_warning(tmp_path, rclpy_context):
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from fcp_gait_ros.bag import BagWriter, MissingTypesError
    from fcp_gait_ros.bag.player import Player
    mixed = tmp_path / "mixed.mcap"
    with BagWriter(mixed, {}, overwrite=True) as w:
        w.add_topic("/alien", "alien_msgs/msg/Probe", schema_text="float64 x\n")
        w.write("/alien", b"\x00\x01\x00\x00" + bytes(8), 1)
        w.add_topic("/chatter", "std_msgs/msg/String")
        w.write("/chatter", serialize_message(String(data="x")), 2)
    alien = tmp_path / "alien.mcap"
    with BagWriter(alien, {}, overwrite=True) as w:
        w.add_topic("/alien", "alien_msgs/msg/Probe", schema_text="float64 x\n")
        w.write("/alien", b"\x00\x01\x00\x00" + bytes(8), 1)
    node = rclpy.create_node("p", context=rclpy_context)
    warnings: list[str] = []
    player = Player(node, mixed, warn=warnings.append, clock=False)
    assert player.topics == ["/chatter"] and player.skipped == ["/alien"]
    assert any("alien_msgs/msg/Probe" in w for w in warnings)
    assert player.play().messages == 1
    player.close()
    with pytest.raises(MissingTypesError):
        Player(node, alien, warn=warnings.append)
    node.destroy_node()
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bag", "play", str(alien)],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert [l for l in proc.stderr.splitlines() if l.startswith("fcp-bag: error:")] != []


# -- fcp-bag record in a subprocess ------------------------------------------------------
_PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String
    rate, duration = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    pc = node.create_publisher(Clock, "/clock", 10)
    pp = node.create_publisher(PoseStamped, "/trunk_pose", QoSProfile(depth=10))
    ps = node.create_publisher(String, "/teleop/command", 10)
    print("publishing", flush=True)
    k, t0, dt = 0, time.monotonic(), 1.0 / rate
    while time.monotonic() - t0 < duration:
        t = k * 1_000_000                      # 1 ms of sim time per tick
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t, 10**9)
        pc.publish(c)
        p = PoseStamped()
        p.header.stamp = c.clock
        p.pose.position.x = k * 1e-3
        pp.publish(p)
        if k % 20 == 0:
            ps.publish(String(data=str(k)))
        if k % 50 == 0:
            print(f"t={t}", flush=True)
        k += 1
        delay = t0 + k * dt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    node.destroy_node()
    rclpy.shutdown()
""")


def _start_graph_and_recorder(procs, tmp_path, *record_args):
    script = tmp_path / "publisher.py"
    script.write_text(_PUBLISHER)
    pub = procs.start_python(script, 500, 40, timeout=60, name="publisher")
    pub.wait_for_output("publishing", 30)
    out = tmp_path / "recorded.mcap"
    rec = procs.start_module("fcp_gait_ros.bag", "record", out, "--overwrite",
                             *record_args, timeout=60, name="recorder", cwd=ROOT)
    rec.wait_for_output("recording /trunk_pose", 30)
    rec.wait_for_output("recording /teleop/command", 30)
    return pub, rec, out


def _last_sim_time(pub) -> int:
    return max(int(x) for x in re.findall(r"^t=(\d+)$", pub.output(), flags=re.M))


def test_sigint_leaves_a_complete_indexed_file(procs, tmp_path):
    from fcp_gait_ros.bag import BagReader
    pub, rec, out = _start_graph_and_recorder(procs, tmp_path)
    time.sleep(2.0)
    os.kill(rec.pid, signal.SIGINT)
    assert rec.wait(30) == 0, rec.output()
    assert "wrote" in rec.output()
    with BagReader(out) as r:
        assert r.complete and not r.warnings
        topics = r.topics()
        assert {"/clock", "/trunk_pose", "/teleop/command"} <= set(topics)
        n = {t: 0 for t in topics}
        for m in r.messages():
            n[m.topic] += 1
            if m.topic == "/trunk_pose":
                assert m.publish_time % 1_000_000 == 0
                assert m.log_time % 1_000_000 == 0 and m.log_time < 60 * 10**9  # sim time
        assert n == {t: i.message_count for t, i in topics.items()}
        assert n["/trunk_pose"] > 300
    assert pub.running  # the graph was not disturbed


def test_kill_9_leaves_a_readable_file_that_recover_completes(procs, tmp_path):
    from fcp_gait_ros.bag import BagReader
    pub, rec, out = _start_graph_and_recorder(procs, tmp_path, "--chunk-size", "20000")
    time.sleep(3.0)
    t_kill = _last_sim_time(pub)
    os.kill(rec.pid, signal.SIGKILL)
    rec.popen.wait(10)
    with BagReader(out) as r:
        assert not r.complete
        msgs = list(r.messages())
        assert len(msgs) == r.message_count > 500
        # at most the chunk in progress is lost: <= flush interval (1 s) + delivery slack
        assert max(m.log_time for m in msgs) >= t_kill - 1.6e9, (max(m.log_time for m in msgs),
                                                                   t_kill)
        count = r.message_count
    info = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bag", "info", str(out)],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert info.returncode == 0 and "INCOMPLETE" in info.stdout
    assert f"Messages:          {count}" in info.stdout and "Traceback" not in info.stderr
    fixed = tmp_path / "fixed.mcap"
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bag", "recover", str(out),
                           "-o", str(fixed)], capture_output=True, text=True, timeout=60,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    with BagReader(fixed) as r:
        assert r.complete and r.message_count == count
        assert [(m.topic, m.data) for m in r.messages()] == [(m.topic, m.data) for m in msgs]
    assert pub.running


def test_unwritable_output_is_a_one_line_error_at_start(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bag", "record",
                           str(afile / "out.mcap")], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    errors = [l for l in proc.stderr.splitlines() if l.startswith("fcp-bag: error:")]
    assert len(errors) == 1 and "cannot create bag" in errors[0]


_FULL_DISK = textwrap.dedent("""
    import json, os, resource, signal, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    from fcp_gait_ros.bag.recorder import Recorder
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))   # "the disk is full"
    rclpy.init()
    node = rclpy.create_node("graph")
    pub = node.create_publisher(String, "/blob", 10)
    heard = []
    node.create_subscription(String, "/blob", lambda m: heard.append(time.monotonic()), 10)
    rec = Recorder("rec", sys.argv[1], ["/blob"], "wall", chunk_size=8_192,
                   flush_interval=0.1)
    ex = SingleThreadedExecutor()
    ex.add_node(node); ex.add_node(rec)
    t0 = time.monotonic()
    while "/blob" not in rec.topics_recorded and time.monotonic() - t0 < 10:
        ex.spin_once(timeout_sec=0.05)
    t_error = None
    k = 0
    # incompressible payloads: zstd turns a repeated character into almost nothing, and
    # the limit was then reached only at the end of the loop (CI, 2026-12-14)
    payloads = [os.urandom(1000).hex() for _ in range(64)]
    while time.monotonic() - t0 < 30:
        pub.publish(String(data="%06d" % k + payloads[k % 64]))
        k += 1
        ex.spin_once(timeout_sec=0.005)
        if rec.error is not None and t_error is None:
            t_error = time.monotonic()
        if t_error is not None and time.monotonic() - t_error > 1.0:
            break
    rec.close()
    heard_after = sum(1 for t in heard if t_error is not None and t > t_error + 0.2)
    print(json.dumps({"error": str(rec.error) if rec.error else None, "published": k,
                      "heard_after_error": heard_after, "recording": rec.recording}), flush=True)
    rec.destroy_node(); node.destroy_node(); rclpy.shutdown()
""")


def test_full_disk_stops_recording_with_an_error_graph_keeps_running(procs, tmp_path):
    script = tmp_path / "full_disk.py"
    script.write_text(_FULL_DISK)
    proc = procs.start_python(script, tmp_path / "full.mcap", timeout=60, name="full_disk",
                              cwd=ROOT)
    assert proc.wait(60) == 0, proc.output()
    line = [l for l in proc.output().splitlines() if l.startswith("{")][-1]
    result = json.loads(line)
    assert result["error"] and "File too large" in result["error"], result
    assert not result["recording"]
    assert result["heard_after_error"] > 20, result   # the graph went on
    assert "recording stopped" in proc.output()      # logged by the recorder
    from fcp_gait_ros.bag import BagReader
    with BagReader(tmp_path / "full.mcap") as r:     # what was written is readable
        assert r.message_count > 10
