"""BagWriter / BagReader / recover / fcp-bag info+recover on files, without a ROS graph.

* the file is a ros2 MCAP as rosbag2 writes it (header, schemas, channels, metadata);
* rosbags' AnyReader (an independent reader) decodes every message, counts match;
* interrupted files (cut anywhere) read up to the last complete chunk and recover;
* missing / non-MCAP / truncated / corrupted files: one-line errors, exit code != 0;
* unwritable output, write failure at run time (file size limit): named errors;
* types that are not installed: skipped with a warning, an error if nothing is left.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fcp_gait_ros.bag import (
    Attachment,
    BagOpenError,
    BagReader,
    BagWriter,
    CorruptBagError,
    MissingTypesError,
    NotMcapError,
    TruncatedBagError,
    recover,
)
from fcp_gait_ros.bag.errors import BagNotFoundError
from fcp_gait_ros.bag.writer import METADATA_NAME

ROOT = Path(__file__).resolve().parents[1]


def _messages(n_pose: int = 3000):
    """(topic, type, cdr, log_time, publish_time) of a synthetic run on a 1 ms sim clock."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    out = []
    for k in range(n_pose):
        t = k * 1_000_000
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t, 10**9)
        out.append(("/clock", "rosgraph_msgs/msg/Clock", serialize_message(c), t, t))
        p = PoseStamped()
        p.header.stamp = c.clock
        p.header.frame_id = "odom"
        p.pose.position.x = k * 0.001
        out.append(("/pose", "geometry_msgs/msg/PoseStamped", serialize_message(p), t + 10, t))
        if k % 10 == 0:
            out.append(("/chatter", "std_msgs/msg/String",
                        serialize_message(String(data=f"tick {k}")), t + 20, t + 20))
    return out


def write_bag(path: Path, messages, chunk_size: int = 32 * 1024, **kw) -> BagWriter:
    w = BagWriter(path, {"scenario": "unit", "parameters": {"gait": {"kp": 600.0}}},
                  [Attachment("scenario.yaml", "name: unit\n", "application/yaml")],
                  chunk_size=chunk_size, overwrite=True, **kw)
    for topic, type_name, data, lt, pt in messages:
        if w.channel_id(topic) is None:
            w.add_topic(topic, type_name)
        w.write(topic, data, lt, pt)
    return w


@pytest.fixture(scope="module")
def messages():
    return _messages()


@pytest.fixture
def bag(tmp_path, messages) -> Path:
    path = tmp_path / "run.mcap"
    write_bag(path, messages).close()
    return path


def run_cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "fcp_gait_ros.bag", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          stdin=subprocess.DEVNULL)


def assert_one_line_error(proc, *needles):
    assert proc.returncode != 0, proc
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    errors = [l for l in lines if l.startswith("fcp-bag: error:")]
    assert len(errors) == 1, proc.stderr
    for n in needles:
        assert n in errors[0], errors[0]


# -- format -----------------------------------------------------------------------------
def test_file_is_a_ros2_mcap_like_rosbag2_writes(bag, messages):
    from mcap.reader import make_reader
    with open(bag, "rb") as f:
        r = make_reader(f)
        header = r.get_header()
        assert header.profile == "ros2"
        assert header.library.startswith("fcp_gait_ros ")
        s = r.get_summary()
        assert {x.name for x in s.schemas.values()} == {
            "rosgraph_msgs/msg/Clock", "geometry_msgs/msg/PoseStamped", "std_msgs/msg/String"}
        assert all(x.encoding == "ros2msg" for x in s.schemas.values())
        for ch in s.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert s.statistics.message_count == len(messages)
        assert len(s.chunk_indexes) > 3
        assert all(ci.compression == "zstd" and ci.message_index_offsets
                   for ci in s.chunk_indexes)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        assert "rosbag2" not in meta
        assert meta[METADATA_NAME]["scenario"] == "unit"
        assert json.loads(meta[METADATA_NAME]["parameters"]) == {"gait": {"kp": 600.0}}
        assert meta[METADATA_NAME]["project_version"]
        assert meta[METADATA_NAME]["git_revision"]
        assert [a.name for a in r.iter_attachments()] == ["scenario.yaml"]


def test_rosbags_anyreader_decodes_every_message(bag, messages):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    expected: dict[str, int] = {}
    for m in messages:
        expected[m[0]] = expected.get(m[0], 0) + 1
    # an empty store: every type must come from the bag's own schema text
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == expected
        decoded: dict[str, int] = {}
        last_x = -1.0
        for conn, _timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            decoded[conn.topic] = decoded.get(conn.topic, 0) + 1
            if conn.topic == "/pose":
                assert msg.header.frame_id == "odom"
                assert msg.pose.position.x > last_x
                last_x = msg.pose.position.x
        assert decoded == expected


def test_reader_order_filters_and_times(bag, messages):
    with BagReader(bag) as r:
        assert r.complete and not r.warnings
        got = list(r.messages())
        assert [m.log_time for m in got] == sorted(m[3] for m in messages)
        assert [(m.topic, m.data) for m in got] == [(m[0], m[2]) for m in messages]
        pose = [m for m in got if m.topic == "/pose"]
        assert all(m.publish_time == m.log_time - 10 for m in pose)
        window = list(r.messages(["/chatter"], start=1.0, duration=0.5))
        assert [m.log_time for m in window] == \
            [m[3] for m in messages if m[0] == "/chatter" and 1e9 <= m[3] < 1.5e9]
        import re
        assert {m.topic for m in r.messages(re.compile("^/c"))} == {"/clock", "/chatter"}
        topics = r.topics()
        assert topics["/pose"].message_count == 3000 and topics["/pose"].installed
        msg = next(iter(r.decoded(["/pose"])))[1]
        assert msg.header.frame_id == "odom"
        assert r.attachment("scenario.yaml") == b"name: unit\n"


# -- interrupted files and recovery ------------------------------------------------------
def _chunk_indexes(path: Path):
    """The chunk index of a complete file, read by mcap."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def _chunk_bounds(path: Path) -> list[tuple[int, int]]:
    """(start, end) byte offsets of every chunk record, from the summary."""
    return [(ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length)
            for ci in _chunk_indexes(path)]


@pytest.mark.parametrize("cut", ["mid_chunk", "after_chunk", "in_summary", "before_footer"])
def test_interrupted_file_reads_up_to_last_complete_chunk_and_recovers(tmp_path, bag, messages,
                                                                        cut):
    data = bag.read_bytes()
    chunks = _chunk_bounds(bag)
    per_chunk_end = [ci.message_end_time for ci in _chunk_indexes(bag)]
    k = len(chunks) // 2
    if cut == "mid_chunk":
        size = (chunks[k][0] + chunks[k][1]) // 2
        keep_chunks = k
    elif cut == "after_chunk":
        size = chunks[k][1]  # the chunk is complete, its message indexes are not
        keep_chunks = k + 1
    elif cut == "in_summary":
        size = len(data) - 200
        keep_chunks = len(chunks)
    else:
        size = len(data) - 5
        keep_chunks = len(chunks)
    part = tmp_path / "killed.mcap"
    part.write_bytes(data[:size])
    end_time = per_chunk_end[keep_chunks - 1]
    expected = [m for m in messages if m[3] <= end_time]
    with BagReader(part) as r:
        assert not r.complete
        assert r.warnings and "no summary" in r.warnings[0]
        got = list(r.messages())
        assert [(m.topic, m.data, m.log_time) for m in got] == \
            [(m[0], m[2], m[3]) for m in expected]
        assert set(r.metadata()) == {METADATA_NAME}
    with pytest.raises(TruncatedBagError):
        BagReader(part, allow_incomplete=False)
    # fcp-bag info reads it (exit 0, a warning), recover completes it
    proc = run_cli("info", part)
    assert proc.returncode == 0, proc.stderr
    assert "INCOMPLETE" in proc.stdout and f"Messages:          {len(expected)}" in proc.stdout
    assert "warning" in proc.stderr and "Traceback" not in proc.stderr
    out = tmp_path / "fixed.mcap"
    proc = run_cli("recover", part, "-o", out)
    assert proc.returncode == 0, proc.stderr
    with BagReader(out) as r:
        assert r.complete and r.message_count == len(expected)
        assert [(m.topic, m.data, m.log_time, m.publish_time) for m in r.messages()] == \
            [(m[0], m[2], m[3], m[4]) for m in expected]
        assert r.metadata()[METADATA_NAME]["scenario"] == "unit"
        assert r.attachments() == [("scenario.yaml", "application/yaml", 11)]
        src_topics = {t: (i.type, i.offered_qos_profiles, i.type_hash)
                      for t, i in r.topics().items()}
    with BagReader(bag) as r0:
        assert src_topics == {t: (i.type, i.offered_qos_profiles, i.type_hash)
                              for t, i in r0.topics().items()}


def test_recover_of_complete_file_is_identical_content(tmp_path, bag):
    out = tmp_path / "copy.mcap"
    report = recover(bag, out)
    assert report.source_complete
    with BagReader(bag) as a, BagReader(out) as b:
        assert list(a.messages()) == list(b.messages())
    with pytest.raises(BagOpenError, match="exists"):
        recover(bag, out)


def test_writer_flushes_old_chunks_by_time(tmp_path, messages):
    """flush_interval closes a chunk by wall time: what was written > interval ago is in
    the file even though the chunk size is never reached (kill -9 loses at most that)."""
    import time
    path = tmp_path / "slow.mcap"
    w = BagWriter(path, {}, chunk_size=10**9, flush_interval=0.2, overwrite=True)
    w.add_topic("/chatter", "std_msgs/msg/String")
    chatter = [m for m in messages if m[0] == "/chatter"][:20]
    for m in chatter[:10]:
        w.write("/chatter", m[2], m[3])
    time.sleep(0.3)
    w.write("/chatter", chatter[10][2], chatter[10][3])  # closes the old chunk
    # the process "dies" here: the file as it is now
    snapshot = tmp_path / "snapshot.mcap"
    snapshot.write_bytes(path.read_bytes())
    with BagReader(snapshot) as r:
        assert [m.data for m in r.messages()] == [m[2] for m in chatter[:11]]
    w.close()


# -- errors -------------------------------------------------------------------------------
def test_missing_non_mcap_truncated_corrupted_are_one_line_errors(tmp_path, bag):
    missing = tmp_path / "nope.mcap"
    text = tmp_path / "notes.mcap"
    text.write_text("this is not a bag\n" * 10)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(bag.read_bytes()[:30])      # inside the header record
    data = bytearray(bag.read_bytes())
    chunk = _chunk_bounds(bag)[1]
    corrupt_chunk = tmp_path / "corrupt_chunk.mcap"
    data_c = bytearray(data)
    for i in range(chunk[0] + 100, chunk[0] + 140):
        data_c[i] ^= 0x5A
    corrupt_chunk.write_bytes(bytes(data_c))
    corrupt_summary = tmp_path / "corrupt_summary.mcap"
    data_s = bytearray(data)
    data_s[len(data) - 300] ^= 0xFF
    corrupt_summary.write_bytes(bytes(data_s))

    with pytest.raises(BagNotFoundError, match="no such file"):
        BagReader(missing)
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        BagReader(text)
    with pytest.raises(NotMcapError, match="empty"):
        BagReader(empty)
    with pytest.raises(TruncatedBagError, match="truncated"):
        BagReader(truncated)
    with pytest.raises(CorruptBagError, match="summary CRC"):
        BagReader(corrupt_summary)
    with BagReader(corrupt_chunk) as r:         # the summary is intact ...
        with pytest.raises(CorruptBagError, match="corrupted"):
            list(r.messages())                   # ... the chunk is not
        with pytest.raises(CorruptBagError):
            r.verify()

    for command in ("info", "play", "recover"):
        assert_one_line_error(run_cli(command, missing), "no such file")
        assert_one_line_error(run_cli(command, text), "not an MCAP file")
        assert_one_line_error(run_cli(command, truncated), "truncated")
    assert_one_line_error(run_cli("info", corrupt_summary), "corrupted")
    assert_one_line_error(run_cli("info", "--verify", corrupt_chunk), "corrupted")
    proc = run_cli("recover", corrupt_chunk, "-o", tmp_path / "salvaged.mcap")
    assert proc.returncode == 0 and "chunk skipped" in proc.stderr, proc.stderr
    with BagReader(tmp_path / "salvaged.mcap") as r, BagReader(bag) as full:
        assert 0 < r.message_count < full.message_count


def test_usage_error_exit_code_2():
    proc = run_cli("info")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_unwritable_output_is_an_error_at_open(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(BagOpenError, match="cannot create bag"):
        BagWriter(afile / "run.mcap", {})
    with pytest.raises(BagOpenError, match="directory"):
        BagWriter(tmp_path, {})
    with pytest.raises(BagOpenError, match="exists"):
        BagWriter(afile, {})
    with pytest.raises(BagOpenError, match="No space left"):
        BagWriter("/dev/full", {}, overwrite=True)


_FSIZE_SCRIPT = textwrap.dedent("""
    import json, resource, signal, sys
    from fcp_gait_ros.bag import BagWriter, BagWriteError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
    w = BagWriter(sys.argv[1], {}, chunk_size=16_384, overwrite=True)
    w.add_topic("/blob", "std_msgs/msg/String")
    import os
    n, err = 0, None
    try:
        for n in range(100_000):
            w.write("/blob", os.urandom(1000), n * 1000)
    except BagWriteError as e:
        err = str(e)
    again = None
    try:
        w.write("/blob", b"x", 0)
    except BagWriteError as e:
        again = str(e)
    w.close()
    print(json.dumps({"written": n, "error": err, "again": again, "failed": bool(w.failed)}))
""")


def test_write_failure_is_a_named_error_when_it_happens(tmp_path):
    """A file-size limit (like a full disk) makes the write that hits it raise
    BagWriteError; later writes raise it again; the part written is recoverable."""
    script = tmp_path / "fsize.py"
    script.write_text(_FSIZE_SCRIPT)
    out = tmp_path / "limited.mcap"
    proc = subprocess.run([sys.executable, str(script), str(out)], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["error"] and "File too large" in result["error"], result
    assert result["again"] == result["error"] and result["failed"]
    assert 100 < result["written"] < 100_000
    with BagReader(out) as r:
        assert not r.complete and r.message_count > 50


# -- unknown types ------------------------------------------------------------------------
def _bag_with_unknown_type(path: Path, with_known: bool) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    w = BagWriter(path, {}, overwrite=True)
    w.add_topic("/alien", "alien_msgs/msg/Probe", schema_text="float64 x\n", type_hash="")
    w.write("/alien", b"\x00\x01\x00\x00" + bytes(8), 1)
    if with_known:
        w.add_topic("/chatter", "std_msgs/msg/String")
        w.write("/chatter", serialize_message(String(data="hi")), 2)
    w.close()


def test_unknown_types_are_skipped_with_a_warning(tmp_path):
    mixed, alien = tmp_path / "mixed.mcap", tmp_path / "alien.mcap"
    _bag_with_unknown_type(mixed, True)
    _bag_with_unknown_type(alien, False)
    warnings: list[str] = []
    with BagReader(mixed) as r:
        got = [(m.topic, msg.data) for m, msg in r.decoded(warn=warnings.append)]
        assert got == [("/chatter", "hi")]
        assert len(warnings) == 1 and "alien_msgs/msg/Probe" in warnings[0]
        assert len(list(r.messages())) == 2  # raw access still works
    with BagReader(alien) as r:
        with pytest.raises(MissingTypesError):
            list(r.decoded(warn=warnings.append))
    proc = run_cli("info", mixed)
    assert proc.returncode == 0
    assert "type not installed" in proc.stdout and "warning" in proc.stderr
    # rosbags decodes the unknown type too: its definition is in the bag
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([mixed], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
        assert len(decoded) == 2 and decoded[0].x == 0.0


def test_recorder_topic_selection():
    from fcp_gait_ros.bag.recorder import topic_selector
    everything = topic_selector(None, None, False)
    assert everything("/clock") and everything("/leg_L1/state")
    assert not everything("/_hidden/topic") and topic_selector(None, None, True)("/_hidden/x")
    names = topic_selector(["/clock", "teleop/command"], None, False)
    assert names("/clock") and names("/teleop/command") and not names("/leg_L1/state")
    regex = topic_selector(r"^/leg_[LR]\d+/", r"command$", False)
    assert regex("/leg_L3/state") and not regex("/leg_L3/command") and not regex("/clock")


def _pitched(pitch_rad: float) -> list[float]:
    return [0.0, float(np.sin(pitch_rad / 2.0)), 0.0, float(np.cos(pitch_rad / 2.0))]   # about y


def test_the_bags_fall_estimate_tells_a_trunk_lying_from_one_leaning_on_its_nose():
    """bag.summary's falls, from trunk poses: a trunk flat on the ground for
    FALL_CONTACT_S has fallen (sim.falls); one pitched onto its front edge (a nose on a
    tread) leans, and one lying for less than FALL_CONTACT_S has not fallen."""
    from fcp_gait_ros.bag.summary import _falls
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.core.scenario import parse_scenario
    from fcp_gait_ros.sim.falls import FALL_CONTACT_S
    cfg = load_config(overrides={"robot.segments": 3})
    t = cfg.robot.trunk
    flat = parse_scenario({"name": "f", "duration_s": 5.0, "terrain": {"type": "flat"},
                           "commands": [{"t": 0.0, "command": "forward"}]}, "<f>")
    dt, every = 0.01, 5
    standing = [1.0, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0]
    lying = [0.0, 0.0, t.height_m / 2.0, 0.0, 0.0, 0.0, 1.0]
    pitch = 0.3                          # nose down: the front bottom edge on the ground
    z = t.depth_m / 2.0 * np.sin(pitch) + t.height_m / 2.0 * np.cos(pitch)
    leaning = [0.0, 0.0, z, *_pitched(pitch)]

    def poses(second, samples):
        return {k * every: np.array([standing, second, standing]) for k in range(samples)}
    long = int(round(FALL_CONTACT_S / (every * dt))) + 3
    fell = _falls(poses(lying, long), cfg, flat, dt)
    assert fell["fallen"] and "trunk2 lay on the ground" in fell["reason"], fell
    assert not _falls(poses(leaning, long), cfg, flat, dt)["fallen"]
    assert not _falls(poses(lying, long // 2), cfg, flat, dt)["fallen"]
