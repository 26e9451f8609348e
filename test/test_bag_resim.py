"""The pieces of ``fcp-bag resim`` and of the run summary, on synthetic bags (no ROS graph).

* the trunk poses and teleop words of a bag, as RecordedRun decodes them (rosbags'
  typestore), equal what rclpy serialised, float64 bit for bit;
* the run metadata the launcher gives the recorder (full parameters, resolved scenario,
  ticks) reads back into the same configuration and scenario -- from the bag alone;
* the schedule: from /fcp/steering (a change of ``sequence`` is a command; a jump by two
  within a tick is rebuilt so the operator's sequence numbers match), else from the
  teleop words (``word@TICK`` exact, plain words one tick after their /clock);
* a short direct run written as a bag re-simulates EQUAL; its poses edited, DIFFERENT;
* bags lacking what a re-simulation needs are one-line errors with exit code 2.
"""
from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

from fcp_gait_ros.bag import BagWriter
from fcp_gait_ros.bag.recorded import RecordedRun
from fcp_gait_ros.bag.runmeta import RESULT_METADATA, run_metadata, scenario_attachment, scenario_to_dict
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.messages import Command
from fcp_gait_ros.ros import cdr

DT_NS = 10_000_000


def _string_cdr(text: str) -> bytes:
    raw = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(raw)) + raw


def _pose_array_cdr(stamp_ns: int, poses: np.ndarray, frame: str = "odom") -> bytes:
    from geometry_msgs.msg import Pose, PoseArray
    from rclpy.serialization import serialize_message
    msg = PoseArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.header.frame_id = frame
    for row in poses:
        p = Pose()
        p.position.x, p.position.y, p.position.z = (float(v) for v in row[:3])
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in row[3:])
        msg.poses.append(p)
    return serialize_message(msg)


def test_recorded_poses_and_words_equal_what_rclpy_serialised(tmp_path):
    pytest.importorskip("rclpy")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    special = [math.nan, -0.0, 5e-324, math.inf, -1.5, 1e300, 0.1]
    words = ["", "left@40", "vorwärts", "x" * 33]
    frames = ["", "o", "odom", "odom_12", "a_longer_frame_id"]
    expected = {}
    path = tmp_path / "poses.mcap"
    with BagWriter(path, {"control_dt_s": "0.01"}, overwrite=True) as w:
        w.add_topic("/fcp/trunk_poses", "geometry_msgs/msg/PoseArray")
        w.add_topic("/fcp/teleop", "std_msgs/msg/String")
        for k, (frame, n) in enumerate((f, n) for f in frames for n in (0, 1, 3, 10)):
            poses = np.array([[special[(i + j + k) % len(special)] for j in range(7)]
                              for i in range(n)]).reshape(n, 7)
            expected[k] = poses
            w.write("/fcp/trunk_poses", _pose_array_cdr(k * DT_NS, poses, frame), k * DT_NS)
        for k, text in enumerate(words):
            w.write("/fcp/teleop", serialize_message(String(data=text)), k * DT_NS)
    run = RecordedRun.read(path)
    assert sorted(run.trunk_poses) == sorted(expected)
    for k, poses in expected.items():
        got = run.trunk_poses[k]
        assert got.shape == poses.shape and got.dtype == np.float64
        assert got.tobytes() == poses.astype("<f8").tobytes()
    assert [(t, topic, text) for t, topic, text in run.inputs] == \
        [(k * DT_NS, "/fcp/teleop", text) for k, text in enumerate(words)]


def test_a_command_of_an_older_message_version_is_a_named_error(tmp_path):
    """A bag whose LegCommands lack this version's fields (the position they carry) is
    named as recorded by another version, not a struct traceback."""
    pytest.importorskip("rclpy")
    from fcp_gait_ros.bag.errors import UnsupportedBagError
    from fcp_gait_ros.core.frames import Side
    from fcp_gait_ros.core.messages import LegCommand
    from fcp_gait_ros.ros import cdr
    c = LegCommand(tick=1, segment=3, side=Side.LEFT, desired_joint_angles=np.zeros(3),
                   desired_tip_position=np.zeros(3), mode=4, ik_clamped=False)
    data = cdr.encode_leg_command(c, DT_NS, b"leg_L3")
    path = tmp_path / "old.mcap"
    with BagWriter(path, {"control_dt_s": "0.01"}, overwrite=True) as w:
        w.add_topic("/fcp/leg_L3/command", "fcp_gait_msgs/msg/LegCommand")
        w.write("/fcp/leg_L3/command", data[:-72], DT_NS)       # without the 9 carried float64
    with pytest.raises(UnsupportedBagError, match="another version"):
        RecordedRun.read(path)
    path.unlink()
    with BagWriter(path, {"control_dt_s": "0.01"}, overwrite=True) as w:
        w.add_topic("/fcp/leg_L3/command", "fcp_gait_msgs/msg/LegCommand")
        w.write("/fcp/leg_L3/command", data, DT_NS)
    assert RecordedRun.read(path).modes == {"L3": {1: 4}}


def _write_spec_bag(path, cfg, scenario, ticks, *, seed=None, drop=(), attach=True, steering=None,
                    teleop=(), extra=None):
    meta = run_metadata(cfg, scenario, ticks, seed=seed, layout="direct")
    for key in drop:
        meta.pop(key, None)
    with BagWriter(path, meta, scenario_attachment(scenario) if attach else [], overwrite=True) as w:
        if steering:
            w.add_topic("/fcp/steering", "fcp_gait_msgs/msg/SteeringCommand")
            for s in steering:
                w.write("/fcp/steering", cdr.encode_steering(s, s.tick * DT_NS), s.tick * DT_NS)
        if teleop:
            w.add_topic("/fcp/teleop", "std_msgs/msg/String")
            for log_tick, word in teleop:
                w.write("/fcp/teleop", _string_cdr(word), log_tick * DT_NS)
        if extra is not None:
            extra(w)


def test_run_metadata_reads_back_into_the_same_configuration_and_scenario(tmp_path):
    from fcp_gait_ros.core.options import resolve_scenario
    cfg = load_config(None, overrides={"gait.kp": 555.5, "sim.pose_publish_period_ticks": 3})
    scenario = resolve_scenario("rough", seed=7)
    path = tmp_path / "spec.mcap"
    _write_spec_bag(path, cfg, scenario, 321, seed=7)
    spec = RecordedRun.read(path).spec()
    assert spec.cfg == cfg and spec.ticks == 321 and spec.ticks_source == "metadata"
    assert scenario_to_dict(spec.scenario) == scenario_to_dict(scenario)
    assert spec.scenario.terrain.seed == 7 and spec.scenario_source == "metadata"
    # without the resolved scenario: the attached file, with the recorded seed applied
    _write_spec_bag(path, cfg, scenario, 321, seed=7, drop=("scenario_resolved",))
    spec = RecordedRun.read(path).spec()
    assert scenario_to_dict(spec.scenario) == scenario_to_dict(scenario)
    assert spec.scenario_source == "attachment rough.yaml"


def _steering(cfg, plan, ticks):
    """SteeringCommands of ticks 0..ticks-1 as the operator sends them; plan: [(tick,
    [commands given at that tick])] (several in one tick: the sequence jumps)."""
    from fcp_gait_ros.core.operator_logic import Operator
    op, out, plan = Operator(cfg), [], list(plan)
    for k in range(ticks):
        while plan and plan[0][0] <= k:
            for command in plan.pop(0)[1]:
                op.set_command(command)
        out.append(op.steering(k))
    return out


def test_schedule_from_steering_reproduces_every_ticks_steering(tmp_path):
    from fcp_gait_ros.core.operator_logic import Operator
    from fcp_gait_ros.core.options import resolve_scenario
    cfg = load_config()
    assert cfg.operator.initial_command == "forward"
    recorded = _steering(cfg, [(0, []), (20, [Command.LEFT]), (50, [Command.FORWARD, Command.RIGHT]),
                               (70, [Command.STOP])], 100)
    assert [recorded[k].sequence for k in (0, 20, 50, 70)] == [0, 1, 3, 4]
    path = tmp_path / "steer.mcap"
    _write_spec_bag(path, cfg, resolve_scenario("flat"), 100, steering=recorded)
    sched = RecordedRun.read(path).schedule(cfg)
    assert sched.source == "/fcp/steering"
    ticks = [t for t, _ in sched.schedule]
    assert ticks == [0, 20, 50, 50, 70]
    assert [c for _, c in sched.schedule][:3] == [Command.FORWARD, Command.LEFT, sched.schedule[2][1]]
    assert sched.schedule[2][1] not in (Command.LEFT, Command.RIGHT)
    assert sched.schedule[3][1] == Command.RIGHT
    assert any("jumped by 2 at tick 50" in n for n in sched.notes)
    op, pending = Operator(cfg), list(sched.schedule)
    for s in recorded:                              # exactly what DirectLoop does per tick
        while pending and pending[0][0] <= s.tick:
            op.set_command(pending.pop(0)[1])
        assert op.steering(s.tick) == s


def test_schedule_falls_back_to_teleop_words(tmp_path):
    from fcp_gait_ros.core.options import resolve_scenario
    cfg = load_config()
    path = tmp_path / "teleop.mcap"
    _write_spec_bag(path, cfg, resolve_scenario("flat"), 100,
                    teleop=[(0, "stop"), (15, "left@25"), (60, "right"), (70, "jump")])
    sched = RecordedRun.read(path).schedule(cfg)
    assert sched.source == "/fcp/teleop"
    assert sched.schedule == [(0, Command.STOP), (25, Command.LEFT), (61, Command.RIGHT)]
    assert any("'jump'" in n for n in sched.notes)
    assert any("1 live input(s) without a tick" in n for n in sched.notes)


@pytest.fixture(scope="module")
def direct_bag(tmp_path_factory):
    """A bag written from a short direct run (steering and trunk poses of every 5th tick,
    the summary at the end), like the simulator and the recorder write them."""
    pytest.importorskip("rclpy")
    from fcp_gait_ros.core.options import resolve_scenario
    from fcp_gait_ros.sim.run import run_scenario
    cfg = load_config()
    scenario = resolve_scenario("flat")
    ticks = 30
    schedule = [(0, Command.FORWARD), (12, Command.RIGHT)]
    poses, steering = {}, []

    def record(run, loop):
        loop.observers.append(lambda k, states, commands: poses.__setitem__(k, run.sim.trunk_poses().copy())
                              if k % cfg.sim.pose_publish_period_ticks == 0 else None)
        inner = loop.operator.steering
        loop.operator.steering = lambda k: steering.append(inner(k)) or steering[-1]
    summary = run_scenario(cfg, scenario, ticks=ticks, schedule=schedule, keep_history=False,
                           hooks=[record]).summary

    def extra(w):
        w.add_topic("/fcp/trunk_poses", "geometry_msgs/msg/PoseArray")
        for k, p in sorted(poses.items()):
            w.write("/fcp/trunk_poses", _pose_array_cdr(k * DT_NS, p), k * DT_NS)
        w.add_metadata(RESULT_METADATA, {"trajectory_sha256": summary["trajectory_sha256"],
                                         "ticks": ticks, "summary": json.dumps(summary)})
    path = tmp_path_factory.mktemp("direct") / "direct.mcap"
    _write_spec_bag(path, cfg, scenario, ticks, steering=steering, extra=extra)
    return path, poses, summary


def test_resim_of_a_direct_run_is_equal(direct_bag, capsys):
    from fcp_gait_ros.bag.cli import main
    path, poses, summary = direct_bag
    assert main(["resim", str(path), "--quiet", "--json", "-"]) == 0
    out = capsys.readouterr().out
    assert "\nEQUAL: all 6 recorded trunk-pose samples are bit-identical" in out
    report = json.loads(out[out.index("{"):])
    assert report["trajectory_sha256"] == summary["trajectory_sha256"]
    assert report["commands"] == "forward@0 right@12" and report["steering_ticks_differing"] == 0


def test_resim_reports_first_differing_tick_and_deviation(direct_bag, tmp_path, capsys):
    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.cli import main
    path, poses, summary = direct_bag
    edited = tmp_path / "edited.mcap"
    with BagReader(path) as r, BagWriter(edited, r.metadata()["fcp_gait_ros"], overwrite=True) as w:
        w.add_metadata(RESULT_METADATA, r.metadata()[RESULT_METADATA])
        for m in r.messages():
            if m.topic not in w.topics:
                w.add_topic(m.topic, m.type)
            data = m.data
            if m.topic == "/fcp/trunk_poses" and m.log_time >= 15 * DT_NS:
                p = poses[m.log_time // DT_NS].copy()
                p[3, 1] = np.nextafter(p[3, 1], np.inf)          # one ulp, one coordinate
                data = _pose_array_cdr(m.log_time, p)
            w.write(m.topic, data, m.log_time, m.publish_time)
    assert main(["resim", str(edited), "--quiet", "--json", "-"]) == 1
    out = capsys.readouterr().out
    assert "DIFFERENT: trunk poses first differ at tick 15 (t=0.15 s), 3 of 6 samples differ" in out
    report = json.loads(out[out.index("{"):])
    assert report["first_differing_tick"] == 15
    assert 0 < report["max_position_deviation_m"] < 1e-15
    assert report["trajectory_sha256_equal"] is True     # the recording was edited, not the run


def _edited_copy(path, poses, out, metadata=None):
    """``path`` with one ulp added to a trunk pose from tick 15 on (and its run metadata
    replaced by ``metadata``)."""
    from fcp_gait_ros.bag import BagReader
    with BagReader(path) as r, BagWriter(out, metadata or r.metadata()["fcp_gait_ros"], overwrite=True) as w:
        w.add_metadata(RESULT_METADATA, r.metadata()[RESULT_METADATA])
        for m in r.messages():
            if m.topic not in w.topics:
                w.add_topic(m.topic, m.type)
            data = m.data
            if m.topic == "/fcp/trunk_poses" and m.log_time >= 15 * DT_NS:
                p = poses[m.log_time // DT_NS].copy()
                p[3, 1] = np.nextafter(p[3, 1], np.inf)
                data = _pose_array_cdr(m.log_time, p)
            w.write(m.topic, data, m.log_time, m.publish_time)
    return out


def test_resim_names_a_recording_from_another_machine(direct_bag, tmp_path, capsys):
    """A bag recorded on another CPU (its trajectory environment in the metadata) that
    differs is reported as DIFFERENT (machine), with what differs."""
    from fcp_gait_ros.bag import BagReader
    from fcp_gait_ros.bag.cli import main
    from fcp_gait_ros.sim.machine import trajectory_environment
    path, poses, summary = direct_bag
    with BagReader(path) as r:
        meta = dict(r.metadata()["fcp_gait_ros"])
    assert json.loads(meta["trajectory_environment"]) == trajectory_environment()
    meta["trajectory_environment"] = json.dumps({**trajectory_environment(), "cpu": "Another CPU 9000",
                                                 "cpu_flags": []})
    edited = _edited_copy(path, poses, tmp_path / "other.mcap", meta)
    assert main(["resim", str(edited), "--quiet", "--json", "-"]) == 1
    out = capsys.readouterr().out
    assert "DIFFERENT (machine): trunk poses first differ at tick 15" in out
    assert "cpu 'Another CPU 9000' there" in out and "cpu_flags [] there" in out
    report = json.loads(out[out.index("{"):])
    assert report["machine_differences"]["cpu"][0] == "Another CPU 9000"


@pytest.mark.parametrize("case, message", [
    ("no metadata", "no 'fcp_gait_ros' metadata record"),
    ("no parameters", "no 'parameters'"),
    ("partial parameters", "missing key"),
    ("no scenario", "holds no scenario"),
    ("no commands", "holds no operator commands"),
])
def test_what_resim_needs_is_named_when_missing(tmp_path, capsys, case, message):
    from fcp_gait_ros.bag.cli import main
    from fcp_gait_ros.core.options import resolve_scenario
    cfg = load_config()
    scenario = resolve_scenario("flat")
    path = tmp_path / "bag.mcap"
    steering = _steering(cfg, [(0, [])], 5)
    if case == "no metadata":
        with BagWriter(path, {}, metadata_name=None, overwrite=True) as w:
            w.add_topic("/fcp/steering", "fcp_gait_msgs/msg/SteeringCommand")
    elif case == "no parameters":
        _write_spec_bag(path, cfg, scenario, 5, drop=("parameters",), steering=steering)
    elif case == "partial parameters":
        meta = run_metadata(cfg, scenario, 5)
        flat = json.loads(meta["parameters"])
        flat.pop("gait.kp")
        meta["parameters"] = json.dumps(flat)
        BagWriter(path, meta, overwrite=True).close()
    elif case == "no scenario":
        _write_spec_bag(path, cfg, scenario, 5, drop=("scenario_resolved",), attach=False,
                        steering=steering)
    else:
        _write_spec_bag(path, cfg, scenario, 5)
    rc = main(["resim", str(path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("fcp-bag: error:") and message in err[0], err

