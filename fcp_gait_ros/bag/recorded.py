"""One recorded run, decoded from a bag: :class:`RecordedRun`, what ``fcp-bag info`` (the run
summary), ``fcp-bag resim`` and ``fcp-report BAG.mcap`` know of a run.

:meth:`RecordedRun.read` reads the bag once and keeps, from the bag alone: the run metadata
(:mod:`fcp_gait_ros.bag.runmeta`) and the result (the ``fcp_gait_ros.result`` record, else
the last ``/fcp/simulator/status`` with a trajectory hash); the configuration and scenario
as run (``problems`` says why one is missing; :meth:`~RecordedRun.spec` raises it as
:class:`ResimError`); the modes of every leg (leg name -> tick -> mode), the
:class:`~fcp_gait_ros.core.messages.LegState` of the first legs (of one leg of every segment
without ``/fcp/trunk_poses``), the trunk poses (tick -> N x 7: x y z qx qy qz qw), the
steering (tick -> SteeringCommand) and the operator inputs (``/fcp/teleop``, ``/cmd_vel``).
:meth:`~RecordedRun.schedule` turns the steering (else the inputs) back into the schedule
of a direct run.  The project's messages are decoded by :mod:`fcp_gait_ros.ros.cdr`, the
standard ones by ``rosbags``' typestore (float64 bit for bit).  No rclpy, no pybullet.
"""
from __future__ import annotations

import dataclasses
import json
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.idl import get_types_from_idl
from rosbags.typesys.msg import get_types_from_msg

from fcp_gait_ros.bag.errors import BagError, UnsupportedBagError
from fcp_gait_ros.bag.reader import BagReader
from fcp_gait_ros.bag.runmeta import RESULT_METADATA
from fcp_gait_ros.bag.writer import METADATA_NAME
from fcp_gait_ros.core.allocation import parse_command
from fcp_gait_ros.core.config import ConfigError, _flatten_dict, from_flat
from fcp_gait_ros.core.messages import Command
from fcp_gait_ros.core.operator_logic import twist_to_command
from fcp_gait_ros.core.scenario import HeightfieldTerrain, ScenarioError, parse_scenario
from fcp_gait_ros.ros import cdr

__all__ = ["RecordedRun", "RecordedSchedule", "RunSpec", "ResimError", "TRUNK_POSES", "STEERING", "TELEOP", "CMD_VEL"]

TRUNK_POSES, STEERING, TELEOP, CMD_VEL = "/fcp/trunk_poses", "/fcp/steering", "/fcp/teleop", "/cmd_vel"
STATUS, CLOCK = "/fcp/simulator/status", "/clock"
_COMMAND_TOPIC = re.compile(r"^/fcp/leg_([LR])(\d+)/command$")
_STANDARD = {TRUNK_POSES: "geometry_msgs/msg/PoseArray", STATUS: "std_msgs/msg/String",
             TELEOP: "std_msgs/msg/String", CMD_VEL: "geometry_msgs/msg/Twist"}


class ResimError(BagError):
    """The bag lacks something a re-simulation needs (the message says what)."""
    exit_code = 2


def _typestore(bag: BagReader):
    """rosbags' typestore of the standard types the run needs, registered from the bag's
    own schemas, as rosbags' AnyReader does it (25 ms, where the Jazzy store takes 200 ms)."""
    store = get_typestore(Stores.EMPTY)
    for schema in bag.schemas.values():
        if schema.name in _STANDARD.values():
            parse = get_types_from_msg if schema.encoding == "ros2msg" else get_types_from_idl
            store.register(parse(schema.data.decode(), schema.name))
    return store


def _pose_array(decode, data: bytes) -> tuple[int, np.ndarray]:
    """geometry_msgs/PoseArray -> (stamp ns, N x 7 poses), float64 bit for bit."""
    m = decode(data, _STANDARD[TRUNK_POSES])
    poses = [(p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
              p.orientation.z, p.orientation.w) for p in m.poses]
    return (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
            np.array(poses, dtype=np.float64).reshape(-1, 7))


@dataclass
class RunSpec:
    """What a re-simulation runs: the recorded configuration, scenario and tick count."""
    cfg: Any
    scenario: Any
    ticks: int
    ticks_source: str            # where the tick count came from
    scenario_source: str         # where the scenario came from
    metadata: dict


@dataclass
class RecordedSchedule:
    """The operator commands of a recorded run, as a DirectLoop schedule."""
    schedule: list              # [(tick, Command)], applied in order
    source: str                 # "/fcp/steering", "/fcp/teleop" (+ "/cmd_vel") or "none"
    steering: dict              # tick -> SteeringCommand (when recorded)
    notes: list                 # approximations made, for the report

    def words(self) -> str:
        """``forward@0 left@1000 ...``"""
        return " ".join(f"{c.name.lower()}@{t}" for t, c in self.schedule) or "-"


@dataclass
class RecordedRun:
    """One run as its bag holds it (module docstring)."""
    path: Path
    metadata: dict
    result: dict
    cfg: Any
    scenario: Any
    scenario_source: str
    problems: dict
    control_dt_s: float
    topics: dict
    duration_s: float
    warnings: list
    modes: dict = field(default_factory=dict)
    command_dt_s: float | None = None
    states: dict = field(default_factory=dict)
    trunk_poses: dict = field(default_factory=dict)
    steering: dict = field(default_factory=dict)
    inputs: list = field(default_factory=list)

    @classmethod
    def read(cls, bag) -> RecordedRun:
        """Decode the run of a bag (a path or an open :class:`BagReader`)."""
        if not isinstance(bag, BagReader):
            with BagReader(bag) as reader:
                return cls.read(reader)
        path, records = bag.path, bag.metadata()
        meta = records.get(METADATA_NAME, {})
        problems: dict[str, ResimError] = {}
        if not records.get(METADATA_NAME):
            problems["metadata"] = ResimError(
                f"{path}: no '{METADATA_NAME}' metadata record (not recorded by this project); cannot re-simulate it")
        cfg = scenario = None
        scenario_source = ""
        try:
            cfg = _parameters(meta, path)
        except ResimError as err:
            problems["parameters"] = err
        try:
            scenario, scenario_source = _scenario(bag, meta, path)
        except ResimError as err:
            problems["scenario"] = err
        try:
            dt = cfg.sim.control_dt_s if cfg is not None else float(meta["control_dt_s"])
        except (KeyError, ValueError):
            dt = None
        run = cls(path=path, metadata=dict(meta), result={}, cfg=cfg, scenario=scenario,
                  scenario_source=scenario_source, problems=problems, control_dt_s=dt,
                  topics=bag.topics(), warnings=list(bag.warnings),
                  duration_s=(bag.end_time - bag.start_time) / 1e9 if bag.message_count else 0.0)
        statuses, stamped = run._decode(bag)
        if run.control_dt_s is None:                # no parameters: the period of the stamps
            run.control_dt_s = run.command_dt_s or 0.01
        dt_ns = int(round(run.control_dt_s * 1e9))
        run.trunk_poses = {int(round(stamp / dt_ns)): poses for stamp, poses in stamped}
        run.result = _result(records.get(RESULT_METADATA), statuses)
        return run

    def _decode(self, bag: BagReader) -> tuple[list, list]:
        """One pass over the topics of interest, in file order (every value is keyed by its
        tick; the inputs are sorted by log time); returns the statuses (log time, JSON) and
        the trunk poses (stamp, poses), sorted."""
        commands = {t: f"{m.group(1)}{m.group(2)}" for t in self.topics if (m := _COMMAND_TOPIC.match(t))}
        self.modes = {leg: {} for leg in commands.values()}
        legs = ["L1", "R1"]
        if TRUNK_POSES not in self.topics:      # the trunk paths from one leg of every segment
            for seg in range(2, max((int(leg[1:]) for leg in self.modes), default=1) + 1):
                legs += [next((f"{s}{seg}" for s in "LR" if f"/fcp/leg_{s}{seg}/state" in self.topics), "")]
        states = {f"/fcp/leg_{leg}/state": leg for leg in legs if f"/fcp/leg_{leg}/state" in self.topics}
        self.states = {leg: {} for leg in states.values()}
        statuses, stamped, unpack_command = [], [], cdr.LEG_COMMAND.unpack
        decode = _typestore(bag).deserialize_cdr
        wanted = [*commands, *states, TRUNK_POSES, STEERING, STATUS, TELEOP, CMD_VEL]
        for m in bag.messages(wanted, log_time_order=False):
            t = m.topic
            if t in commands:
                try:
                    v = unpack_command(m.data)
                except struct.error:        # a shorter LegCommand: fcp_gait_msgs of an older version
                    raise UnsupportedBagError(
                        f"{self.path}: a LegCommand on {t} of {len(m.data)} bytes does not have the fields of "
                        "this version's fcp_gait_msgs/LegCommand (recorded by another version of "
                        "fcp_gait_ros?); read it with that version") from None
                self.modes[commands[t]][v[0]] = v[9]
                if self.command_dt_s is None and v[0] > 0:
                    self.command_dt_s = cdr.stamp_ns(m.data) / v[0] / 1e9
            elif t in states:
                s = cdr.decode_leg_state(m.data)
                self.states[states[t]][s.tick] = s
            elif t == TRUNK_POSES:
                stamped.append(_pose_array(decode, m.data))
            elif t == STEERING:
                s = cdr.decode_steering(m.data)
                self.steering[s.tick] = s
            elif t == STATUS:
                statuses.append((m.log_time, decode(m.data, _STANDARD[t]).data))
            elif t == TELEOP:
                self.inputs.append((m.log_time, t, decode(m.data, _STANDARD[t]).data))
            else:
                tw = decode(m.data, _STANDARD[CMD_VEL])
                self.inputs.append((m.log_time, t, (tw.linear.x, tw.angular.z)))
        self.inputs.sort(key=lambda item: item[0])
        return sorted(statuses, key=lambda item: item[0]), sorted(stamped, key=lambda item: item[0])

    @property
    def clock_ticks(self) -> int | None:
        """The number of ``/clock`` messages (one per tick), None without ``/clock``."""
        return self.topics[CLOCK].message_count if CLOCK in self.topics else None

    def spec(self) -> RunSpec:
        """(cfg, scenario, ticks) of the recorded run; ResimError names what is missing."""
        for key in ("metadata", "parameters", "scenario"):
            if key in self.problems:
                raise self.problems[key]
        meta, ticks, source = self.metadata, None, None
        if meta.get("ticks"):
            ticks, source = int(meta["ticks"]), "metadata"
        elif self.result.get("ticks"):
            ticks, source = int(self.result["ticks"]), self.result.get("source", "result")
        elif meta.get("duration_s"):
            ticks = max(1, int(round(float(meta["duration_s"]) / self.cfg.sim.control_dt_s)))
            source = "metadata duration_s"
        if ticks is None:
            raise ResimError(f"{self.path}: the bag does not say how many ticks the run had (no "
                             "'ticks' or 'duration_s' metadata, no finished simulator status)")
        return RunSpec(self.cfg, self.scenario, ticks, source, self.scenario_source, dict(meta))

    def schedule(self, cfg=None) -> RecordedSchedule:
        """The schedule of the run: from ``/fcp/steering`` (every change of ``sequence`` at
        tick k gives (k, command); a jump by more than one within a tick is rebuilt as a
        chain of commands), else from the teleop input: ``word@TICK`` at TICK, a plain word
        (or a /cmd_vel Twist) one tick after the ``/clock`` it was logged at (before the
        first ``/clock``: tick 0) -- an approximation the notes mention."""
        cfg = cfg if cfg is not None else self.cfg
        if self.steering:
            return _steering_schedule(self.steering, parse_command(cfg.operator.initial_command))
        dt_ns = int(round(cfg.sim.control_dt_s * 1e9))
        items, notes, sources = [], [], []
        approx = 0
        for i, (log_time, topic, value) in enumerate(self.inputs):
            tick = 0 if log_time <= 0 else log_time // dt_ns + 1   # a live input: after its /clock
            text = value.strip() if topic == TELEOP else ""
            word, at, tick_text = text.partition("@")
            try:
                command = parse_command(word) if topic == TELEOP else \
                    twist_to_command(value[0], value[1], cfg.operator.twist_deadband)
            except ValueError:
                if topic == TELEOP:
                    notes.append(f"ignored teleop input {text!r} (not a command)")
                continue
            if at:
                try:
                    tick = int(tick_text)
                except ValueError:
                    notes.append(f"ignored teleop input {text!r} (bad tick)")
                    continue
            else:
                approx += tick > 0
            if topic not in sources:
                sources.append(topic)
            items.append((tick, i, command))
        items.sort()
        if approx:
            notes.append(f"{approx} live input(s) without a tick: taken to act one tick after the "
                         "/clock they were logged at (the graph does the same; a race can move them by a tick)")
        return RecordedSchedule([(t, c) for t, _, c in items], " + ".join(sources) or "none", {}, notes)


def _parameters(meta: dict, path) -> Any:
    text = meta.get("parameters")
    if not text:
        raise ResimError(f"{path}: the bag has no 'parameters' in its '{METADATA_NAME}' metadata "
                         "(recorded without the run's parameter set, e.g. by an older fcp-launch); "
                         "cannot re-simulate it")
    try:
        data = yaml.safe_load(text)          # JSON is YAML; a ROS parameter file too
    except yaml.YAMLError as err:
        raise ResimError(f"{path}: the recorded parameters are not valid JSON/YAML: {err}") from None
    if not isinstance(data, dict):
        raise ResimError(f"{path}: the recorded parameters are not a mapping")
    if any(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
        merged: dict = {}
        for section in data.values():
            if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
                merged.update(_flatten_dict(section["ros__parameters"]))
        data = merged
    elif any(isinstance(v, dict) for v in data.values()):
        data = _flatten_dict(data)
    try:
        return from_flat(data, source=f"{path} (recorded parameters)")
    except ConfigError as err:
        raise ResimError(f"cannot re-simulate: {err} (the bag must hold the full parameter set)") from None


def _scenario(reader: BagReader, meta: dict, path):
    try:
        if meta.get("scenario_resolved"):
            data = json.loads(meta["scenario_resolved"])
            return parse_scenario(data, source=f"{path} (recorded scenario)"), "metadata"
        names = [a[0] for a in reader.attachments()]
        name = meta.get("scenario_file")
        if name not in names:
            yamls = [n for n in names if n.endswith((".yaml", ".yml"))]
            name = yamls[0] if len(yamls) == 1 else None
        if name is None:
            raise ResimError(f"{path}: the bag holds no scenario (neither 'scenario_resolved' "
                             f"metadata nor a scenario file attachment); cannot re-simulate it")
        scenario = parse_scenario(yaml.safe_load(reader.attachment(name).decode("utf-8")), source=f"{path}:{name}")
        if meta.get("seed") and isinstance(scenario.terrain, HeightfieldTerrain):
            scenario = dataclasses.replace(
                scenario, terrain=dataclasses.replace(scenario.terrain, seed=int(meta["seed"])))
        return scenario, f"attachment {name}"
    except (ScenarioError, ValueError, yaml.YAMLError) as err:
        raise ResimError(f"cannot re-simulate: the recorded scenario is invalid: {err}") from None


def _result(record: dict | None, statuses: list) -> dict:
    """The run's result: the result record, else the last simulator status with a hash.
    Keys (when known): ``trajectory_sha256``, ``ticks``, ``summary`` (dict),
    ``clock_wall_time_s``, ``clock_messages``, ``source``, ``status``."""
    out: dict = {}
    for key, kind in (("summary", json.loads), ("trajectory_sha256", str), ("ticks", int),
                      ("clock_messages", int), ("clock_wall_time_s", float)):
        try:
            if (record or {}).get(key):
                out[key] = kind(record[key])
        except ValueError:
            pass
    if record:
        out["source"] = f"metadata '{RESULT_METADATA}'"
    if "trajectory_sha256" in out and "ticks" in out:
        return out
    last = None
    for _, text in statuses:
        try:
            st = json.loads(text)
        except ValueError:
            continue
        if st.get("trajectory_sha256") or last is None or not last.get("trajectory_sha256"):
            last = st
    if last:
        if last.get("trajectory_sha256") and "trajectory_sha256" not in out:
            out["trajectory_sha256"], out["source"] = last["trajectory_sha256"], STATUS
        if "ticks" not in out and last.get("state") == "finished" and last.get("tick"):
            out["ticks"] = int(last["tick"])
        out.setdefault("status", last)
    return out


def _chain(prev, final, n: int) -> list:
    """n commands, each different from the one before (starting after ``prev``), ending
    with ``final``: what the operator must have received for its sequence number to grow
    by n within one tick."""
    out = []
    for i in range(n - 1):
        prev = next(c for c in Command if c != prev and (i < n - 2 or c != final))
        out.append(prev)
    return out + [final]


def _steering_schedule(steering: dict, initial) -> RecordedSchedule:
    schedule, notes = [], []
    prev_cmd, prev_seq = initial, 0
    for tick in sorted(steering):
        s = steering[tick]
        if not schedule and s.sequence == prev_seq:
            # the command in force from the start (a no-op for the operator; listed so
            # that the schedule names every command of the run)
            schedule.append((tick, s.command))
            if s.command != prev_cmd:
                notes.append(f"the recorded steering starts with '{s.command.name.lower()}' "
                             f"but operator.initial_command is '{prev_cmd.name.lower()}'")
        elif s.sequence != prev_seq:
            n = s.sequence - prev_seq
            if n >= 1 and not (n == 1 and s.command == prev_cmd):
                schedule.extend((tick, c) for c in _chain(prev_cmd, s.command, n))
                if n > 1:
                    notes.append(f"sequence jumped by {n} at tick {tick}: rebuilt as {n} commands within that tick")
            else:
                schedule.append((tick, s.command))
                notes.append(f"unexpected sequence {s.sequence} after {prev_seq} at tick {tick}")
        elif s.command != prev_cmd:
            schedule.append((tick, s.command))
            notes.append(f"command changed without a new sequence number at tick {tick}")
        prev_cmd, prev_seq = s.command, s.sequence
    if min(steering) != 0:
        notes.append(f"the recorded steering starts at tick {min(steering)}, not 0")
    return RecordedSchedule(schedule, STEERING, steering, notes)
