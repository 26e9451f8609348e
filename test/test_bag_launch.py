"""A bag of a real run, end to end (docs/bags.md): ``fcp-launch --record`` in the default
``processes`` layout, then every tool on that bag.

One short run on flat ground with three commands (forward at t=0, left at 0.4 s, forward
at 2.5 s; 3 s of sim time = 300 ticks), recorded once for the module.  It is this long
because the commands act only through the first legs' new contact points: the first of
them was chosen at tick 216 when this was written (before it, even ``stop`` gave the same
trajectory), so a shorter run could not tell the recorded commands from any others.

* rosbags' AnyReader (over the bare .mcap, types from the bag's schemas) decodes every
  message of every topic: /clock, /fcp/teleop, /fcp/steering and each leg's lockstep
  topics hold one message per tick (the teleop topic the three commands);
* ``fcp-bag info`` shows topics, counts, rates, duration and the run summary, whose
  figures equal the simulator's summary.json;
* ``fcp-bag play`` replays it into a subscriber, byte for byte;
* ``fcp-bag resim`` reports EQUAL (trunk poses of every /fcp/trunk_poses message, the
  recorded trajectory_sha256 and the steering of every tick);
* a copy whose /fcp/steering was edited (the left turn made a right turn) is DIFFERENT,
  from a tick after the edit; a copy without the parameters cannot be re-simulated (exit
  2, one line naming what is missing).
"""
from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosproc import LOCKSTEP_ARGS

pytestmark = pytest.mark.ros

TICKS = 300
LEFT_TICK, FORWARD_TICK = 40, 250     # the scenario's commands, in ticks
SCENARIO = """\
name: flat_bag
description: flat ground, forward, a short left turn, forward again (test of the bag tools)
duration_s: 30.0
terrain:
  type: flat
commands:
  - {t: 0.0, command: forward}
  - {t: 0.4, command: left}
  - {t: 2.5, command: forward}
"""
SEGMENTS = 10
COMMANDS = f"forward@0 left@{LEFT_TICK} forward@{FORWARD_TICK}"


@pytest.fixture(scope="module")
def run(mprocs, tmp_path_factory):
    """(bag path, run folder, summary dict) of one recorded run."""
    base = tmp_path_factory.mktemp("bagrun")
    scenario = base / "flat_bag.yaml"
    scenario.write_text(SCENARIO)
    bag = base / "run.mcap"
    launcher = mprocs.start_module("fcp_gait_ros.launch.cli", "--scenario", scenario, "--duration",
                                   TICKS * 0.01, "--run-dir", base / "run", "--record", bag, "--quiet",
                                   *LOCKSTEP_ARGS, name="launch", timeout=200)
    rc = launcher.wait(200)
    assert rc == 0, launcher.output()
    summary = json.loads((base / "run" / "summary.json").read_text())
    assert summary["deadline_misses"] == 0 and summary["schedule_slips"] == 0, summary
    return bag, base / "run", summary


def _cli(mprocs, *args, name: str, timeout: float = 120):
    p = mprocs.start([sys.executable, "-m", "fcp_gait_ros.bag", *map(str, args)], name=name,
                     timeout=timeout)
    rc = p.wait(timeout)
    return rc, p.output()


def _leg_topics():
    out = []
    for i in range(1, SEGMENTS + 1):
        for s in "LR":
            out += [f"/fcp/leg_{s}{i}/state", f"/fcp/leg_{s}{i}/command", f"/fcp/leg_{s}{i}/in_mode_4"]
            if i > 1:
                out.append(f"/fcp/leg_{s}{i}/contact")
    return out


def test_rosbags_decodes_every_message_of_every_topic(run):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    bag, _, _ = run
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        decoded: dict[str, list] = {}
        for conn, _, raw in reader.messages():
            decoded.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert {t: len(v) for t, v in decoded.items()} == {t: n for t, n in counts.items() if n}
    leg_topics = _leg_topics()
    assert len(leg_topics) == 8 * SEGMENTS - 2
    # every tick: /clock, the steering, each leg's state and command (which carries its
    # position for the rear leg: sim.fore_position: in_command, no position topic);
    # Contact and In-Mode-4 only when they change (sim.lockstep_messages: on_change), at least once
    assert not [t for t in counts if t.endswith("/position")]
    on_change = [t for t in leg_topics if t.endswith(("/contact", "/in_mode_4"))]
    for topic in ["/clock", "/fcp/steering"] + [t for t in leg_topics if t not in on_change]:
        assert counts.get(topic) == TICKS, (topic, counts.get(topic))
    for topic in on_change:
        assert 1 <= counts.get(topic, 0) <= TICKS, (topic, counts.get(topic))
    assert [c.clock.sec * 10**9 + c.clock.nanosec for c in decoded["/clock"]] == \
        [k * 10_000_000 for k in range(TICKS)]
    assert sorted(m.tick for m in decoded["/fcp/leg_R7/command"]) == list(range(TICKS))
    assert all(0.0 <= m.propulsion_distance < 1.0 and np.isfinite(m.tip_position).all()
               for m in decoded["/fcp/leg_R7/command"])               # the carried position
    assert [m.data for m in decoded["/fcp/teleop"]] == ["forward", f"left@{LEFT_TICK}", f"forward@{FORWARD_TICK}"]
    steer = {m.tick: (m.command, m.sequence) for m in decoded["/fcp/steering"]}
    a, b = LEFT_TICK, FORWARD_TICK
    assert steer[a - 1][0] == steer[b][0] != steer[a][0] == steer[b - 1][0]
    assert steer[a][1] == steer[a - 1][1] + 1 and steer[b][1] == steer[b - 1][1] + 1
    assert counts["/fcp/trunk_poses"] == TICKS // 5
    assert len(decoded["/fcp/trunk_poses"][0].poses) == SEGMENTS


def test_info_shows_topics_rates_duration_and_the_run_summary(run, mprocs):
    bag, _, summary = run
    rc, out = _cli(mprocs, "info", bag, name="info", timeout=60)
    assert rc == 0, out
    assert "State:             complete, indexed" in out
    assert re.search(rf"Duration:\s+{(TICKS - 1) * 0.01:.2f}\d* s", out), out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("/fcp/leg_L3/state "))
    assert re.search(rf"fcp_gait_msgs/msg/LegState\s+{TICKS}\s+100\.\d\d Hz", line), line
    assert re.search(r"/fcp/teleop\s+std_msgs/msg/String\s+3\s", out), out
    section = out[out.index("Run summary:"):]
    assert f"commands:        {COMMANDS} (from /fcp/steering)" in section
    assert f"{summary['forward_m']:+.3f} m along the initial heading" in section
    assert "distance:" in section and "; agrees)" in section
    assert "heading change:" in section and "(agrees)" in section
    assert re.search(r"falls:\s+none: no trunk upside down", section), section
    assert re.search(r"steps per leg:.*\(agrees\)", section), section
    assert f"RTF {summary['rtf']}" in section
    assert summary["trajectory_sha256"] in section


def test_run_summary_from_messages_equals_the_simulators(run):
    from fcp_gait_ros.bag.recorded import RecordedRun
    from fcp_gait_ros.bag.summary import compute_summary
    bag, _, summary = run
    recorded = RecordedRun.read(bag)
    s, stored = compute_summary(recorded), recorded.result
    # the bag holds the run folder's final summary.json (schedule slips included)
    assert stored["source"] == "metadata 'fcp_gait_ros.result'" and stored["summary"] == summary
    assert s["ticks"] == TICKS and s["sim_time_s"] == summary["sim_time_s"]
    assert s["pose_source"] == "/fcp/leg_L1/state" and s["pose_ticks"] == (0, TICKS - 1)
    for key in ("forward_m", "lateral_m", "heading_change_deg"):
        assert s[key] == summary[key], key
    steps = list(s["steps_per_leg"].values())
    assert (min(steps), max(steps)) == (summary["steps_per_leg"]["min"], summary["steps_per_leg"]["max"])
    assert s["falls"]["fallen"] is summary["fallen"] is False
    assert s["trajectory_sha256"] == summary["trajectory_sha256"]


def test_play_replays_the_bag_into_a_subscriber(run, mprocs, rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.schema import get_message_class
    bag, _, _ = run
    topics = ["/fcp/steering", "/fcp/trunk_poses", "/fcp/leg_L1/state", "/fcp/teleop"]
    with BagReader(bag) as r:
        expected: dict[str, list[bytes]] = {}
        for m in r.messages(topics):
            expected.setdefault(m.topic, []).append(m.data)
        types = {t: get_message_class(r.topics()[t].type) for t in topics + ["/clock"]}
    node = rclpy.create_node("bag_play_listener", context=rclpy_context)
    got: dict[str, list[bytes]] = {t: [] for t in types}
    for t, cls in types.items():
        node.create_subscription(cls, t, lambda data, t=t: got[t].append(data), QoSProfile(depth=1000),
                                 raw=True)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    try:
        player = mprocs.start([sys.executable, "-m", "fcp_gait_ros.bag", "play", str(bag), "--rate", "4",
                               "--topics", *topics, "--wait-for-subscribers", "30"], name="play",
                              timeout=90)
        deadline = time.monotonic() + 90
        while player.running and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        assert player.wait(5) == 0, player.output()
    finally:
        ex.shutdown()
        node.destroy_node()
    for t in topics:
        assert got[t] == expected[t], f"{t}: {len(got[t])} of {len(expected[t])} messages"
    assert len(got["/clock"]) == TICKS          # /clock from the bag, for nodes on sim time


def test_resim_reports_equal(run, mprocs, tmp_path):
    bag, _, summary = run
    report = tmp_path / "resim.json"
    rc, out = _cli(mprocs, "resim", bag, "--json", report, name="resim", timeout=150)
    assert rc == 0, out
    assert re.search(rf"^EQUAL: all {TICKS // 5} recorded trunk-pose samples are bit-identical; trajectory_sha256 ",
                     out, re.M), out
    r = json.loads(report.read_text())
    assert r["equal"] and r["trajectory_sha256_equal"] is True
    assert r["trajectory_sha256"] == summary["trajectory_sha256"]
    assert r["commands"] == COMMANDS and r["commands_source"] == "/fcp/steering"
    assert r["pose_samples"] == TICKS // 5 and r["pose_samples_differing"] == 0
    assert r["steering_ticks_compared"] == TICKS and r["steering_ticks_differing"] == 0
    assert r["trajectory_sha256_source"] == "metadata 'fcp_gait_ros.result'"


def _copy(src: Path, dst: Path, edit_message=None, edit_meta=None) -> None:
    """Rewrite ``src`` into ``dst`` with BagWriter, optionally editing messages / metadata."""
    from fcp_gait_ros.bag import Attachment, BagReader, BagWriter
    from fcp_gait_ros.bag.writer import METADATA_NAME
    with BagReader(src) as r:
        meta = r.metadata()
        own = dict(meta.pop(METADATA_NAME))
        if edit_meta is not None:
            edit_meta(own)
        atts = [Attachment(name, r.attachment(name), media) for name, media, _ in r.attachments()]
        with BagWriter(dst, own, atts) as w:
            for name, data in meta.items():
                w.add_metadata(name, data)
            for _cid, ch in sorted(r.channels.items()):
                schema = r.schemas[ch.schema_id]
                w.add_topic(ch.topic, schema.name, qos_profiles=ch.metadata["offered_qos_profiles"],
                            type_hash=ch.metadata["topic_type_hash"],
                            schema_text=schema.data.decode(), schema_encoding=schema.encoding)
            for m in r.messages():
                data = edit_message(m) if edit_message is not None else m.data
                w.write(m.topic, data, m.log_time, m.publish_time)


def test_resim_of_a_bag_with_edited_steering_is_different(run, mprocs, tmp_path):
    from fcp_gait_ros.bag.recorded import RecordedRun
    from fcp_gait_ros.core.messages import Command
    from fcp_gait_ros.core.operator_logic import Operator
    from fcp_gait_ros.ros import cdr
    bag, _, _ = run
    cfg = RecordedRun.read(bag).spec().cfg          # the parameters the run had, not today's config

    def right_instead_of_left(m):
        if m.topic != "/fcp/steering":
            return m.data
        s = cdr.decode_steering(m.data)
        if s.command != Command.LEFT:
            return m.data
        _, _, frame, _ = cdr.STEERING.header(m.data)
        op = Operator(cfg)                              # what the operator sends for 'right'
        op.restore(Command.RIGHT, s.sequence)
        edited = op.steering(s.tick)
        return cdr.encode_steering(edited, m.publish_time, frame.encode())
    edited = tmp_path / "edited.mcap"
    _copy(bag, edited, edit_message=right_instead_of_left)
    report = tmp_path / "resim.json"
    rc, out = _cli(mprocs, "resim", edited, "--json", report, name="resim-edited", timeout=150)
    assert rc == 1, out
    assert re.search(r"^DIFFERENT: trunk poses first differ at tick \d+ ", out, re.M), out
    r = json.loads(report.read_text())
    assert r["commands"] == COMMANDS.replace("left", "right")
    assert not r["equal"] and r["trajectory_sha256_equal"] is False
    assert LEFT_TICK < r["first_differing_tick"] <= FORWARD_TICK and r["max_position_deviation_m"] > 0
    assert r["steering_ticks_differing"] == 0      # the edited commands were reproduced


def test_resim_of_a_bag_without_parameters_is_a_clear_error(run, mprocs, tmp_path):
    bag, _, _ = run
    stripped = tmp_path / "noparams.mcap"
    _copy(bag, stripped, edit_meta=lambda meta: meta.pop("parameters"))
    rc, out = _cli(mprocs, "resim", stripped, name="resim-noparams", timeout=60)
    assert rc == 2, out
    errors = [ln for ln in out.splitlines() if ln.startswith("fcp-bag: error:")]
    assert len(errors) == 1 and "no 'parameters'" in errors[0], out
    assert "Traceback" not in out


def test_resim_of_a_recovered_interrupted_bag_compares_what_it_holds(run, mprocs, tmp_path):
    """A recording cut off mid-run (as by kill -9), recovered: no result record, no final
    status; resim re-runs only as far as the bag goes and compares that part."""
    bag, _, _ = run
    cut = tmp_path / "cut.mcap"
    data = bag.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    rc, out = _cli(mprocs, "recover", cut, "-o", tmp_path / "fixed.mcap", name="recover", timeout=60)
    assert rc == 0, out
    report = tmp_path / "resim.json"
    rc, out = _cli(mprocs, "resim", tmp_path / "fixed.mcap", "--json", report, name="resim-cut", timeout=150)
    assert rc == 0, out
    r = json.loads(report.read_text())
    assert r["recorded_trajectory_sha256"] is None and 0 < r["ticks"] < TICKS
    from fcp_gait_ros.bag import BagReader
    with BagReader(tmp_path / "fixed.mcap") as reader:
        held = reader.topics()["/fcp/trunk_poses"].message_count
    assert r["pose_samples"] == held > 0 and r["pose_samples_differing"] == 0
    assert any(f"the bag ends at tick {r['ticks'] - 1} of the run's {TICKS}" in n for n in r["notes"]), r["notes"]
    assert re.search(rf"^EQUAL: all {r['pose_samples']} recorded trunk-pose samples are bit-identical$", out, re.M), out
