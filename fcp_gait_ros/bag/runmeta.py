"""What a bag must carry to be re-simulated, and how it is read back (docs/bags.md).

``fcp-launch --record`` stores in the ``fcp_gait_ros`` metadata record (written at open,
so it survives a killed recorder):

* ``scenario`` (name), ``scenario_source`` (the path it was loaded from) and
  ``scenario_resolved``: the scenario exactly as run (``--seed`` applied), as JSON in the
  scenario-file schema (:func:`scenario_to_dict`); the scenario file itself goes in as an
  attachment (``scenario_file`` names it);
* ``parameters``: the *full* parameter set the nodes ran with (``config.flatten`` of the
  loaded configuration: shipped file + overlays + overrides), as JSON, with
  ``parameters_format: flat-json``;
* ``ticks``, ``duration_s``, ``control_dt_s``, ``seed``, ``layout``;

and, at close, a record ``fcp_gait_ros.result`` (:data:`recorder.RESULT_METADATA`) with the
run summary of the simulator (``trajectory_sha256``...) and the wall time of the recording.

:func:`load_run_spec` reads that back into (cfg, scenario, ticks) -- from the bag only,
never from the files on disk -- and raises :class:`ResimError` naming what is missing.
No rclpy, no pybullet.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from fcp_gait_ros.bag.errors import BagError
from fcp_gait_ros.bag.writer import METADATA_NAME, Attachment

__all__ = ["ResimError", "RESULT_METADATA", "RECORDER_NICE", "run_metadata", "scenario_to_dict",
           "scenario_attachment", "recorder_cli_args", "recorder_nice", "recorder_kwargs", "RunSpec",
           "load_run_spec", "recorded_result", "last_sim_status", "RecordedSchedule",
           "recorded_schedule"]

RESULT_METADATA = "fcp_gait_ros.result"     # = recorder.RESULT_METADATA (no rclpy import here)
#: ``fcp-launch --record`` runs its recorder process at this niceness (docs/bags.md, "Cost")
RECORDER_NICE = 10
PARAMETERS_FORMAT = "flat-json"


class ResimError(BagError):
    """The bag lacks something a re-simulation needs (the message says what)."""
    exit_code = 2


# ------------------------------------------------------------------------------ writing side
def scenario_to_dict(scenario) -> dict:
    """A :class:`~fcp_gait_ros.core.scenario.Scenario` in the scenario-file schema
    (``parse_scenario`` of the result gives the same scenario back)."""
    terrain = {k: (list(v) if isinstance(v, tuple) else v)
               for k, v in dataclasses.asdict(scenario.terrain).items() if v is not None}
    return {"name": scenario.name, "description": scenario.description,
            "duration_s": scenario.duration_s, "terrain": terrain,
            "commands": [{"t": c.t, "command": c.command} for c in scenario.commands]}


def run_metadata(cfg, scenario, ticks: int, *, seed: Optional[int] = None,
                 layout: Optional[str] = None) -> dict[str, str]:
    """The ``fcp_gait_ros`` metadata entries of a launcher run (strings)."""
    from fcp_gait_ros.core.config import flatten
    dt = cfg.sim.control_dt_s
    out = {
        "scenario": scenario.name,
        "scenario_source": str(scenario.source),
        "scenario_resolved": json.dumps(scenario_to_dict(scenario), sort_keys=True),
        "parameters": json.dumps(flatten(cfg), sort_keys=True),
        "parameters_format": PARAMETERS_FORMAT,
        "ticks": str(int(ticks)),
        "duration_s": repr(ticks * dt),
        "control_dt_s": repr(dt),
        "segments": str(cfg.robot.segments),
    }
    if seed is not None:
        out["seed"] = str(int(seed))
    if layout is not None:
        out["layout"] = layout
    source = Path(str(scenario.source))
    if source.is_file():
        out["scenario_file"] = source.name
    return out


def scenario_attachment(scenario) -> list[Attachment]:
    source = Path(str(scenario.source))
    return [Attachment.from_file(source)] if source.is_file() else []


def recorder_nice() -> int:
    """CPU priority decrease of the launcher's recorder process: :data:`RECORDER_NICE`, or
    ``$FCP_BAG_RECORDER_NICE`` (0 = the graph's priority)."""
    import os
    try:
        return int(os.environ.get("FCP_BAG_RECORDER_NICE", RECORDER_NICE))
    except ValueError:
        return RECORDER_NICE


def recorder_cli_args(cfg, scenario, ticks: int, *, seed: Optional[int], layout: str,
                      summary_file: Optional[Path]) -> list[str]:
    """Arguments for ``fcp-bag record`` (after the output path) carrying the run metadata
    (the launcher passes ``--scenario FILE`` itself, which attaches the scenario file),
    the summary file to store at the end and the recorder's CPU priority (``--nice``)."""
    meta = run_metadata(cfg, scenario, ticks, seed=seed, layout=layout)
    args = ["--meta", *[f"{k}={v}" for k, v in meta.items()], "--nice", str(recorder_nice())]
    if summary_file is not None:
        args += ["--summary-file", str(summary_file)]
    return args


def recorder_kwargs(cfg, scenario, ticks: int, *, seed: Optional[int], layout: str,
                    summary_file: Optional[Path]) -> dict[str, Any]:
    """Keyword arguments for an in-process :class:`~fcp_gait_ros.bag.recorder.Recorder`."""
    return {"metadata": run_metadata(cfg, scenario, ticks, seed=seed, layout=layout),
            "attachments": scenario_attachment(scenario),
            "summary_file": None if summary_file is None else str(summary_file)}


# ------------------------------------------------------------------------------ reading side
@dataclass
class RunSpec:
    cfg: Any
    scenario: Any
    ticks: int
    ticks_source: str            # where the tick count came from
    scenario_source: str         # where the scenario came from
    metadata: dict


def _parameters(meta: dict, path) -> Any:
    import yaml

    from fcp_gait_ros.core.config import ConfigError, _flatten_dict, from_flat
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
        raise ResimError(f"cannot re-simulate: {err} (the bag must hold the full parameter set)") \
            from None


def _scenario(reader, meta: dict, path):
    import yaml

    from fcp_gait_ros.core.scenario import HeightfieldTerrain, ScenarioError, parse_scenario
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
        scenario = parse_scenario(yaml.safe_load(reader.attachment(name).decode("utf-8")),
                                  source=f"{path}:{name}")
        if meta.get("seed"):
            terrain = scenario.terrain
            if isinstance(terrain, HeightfieldTerrain):
                scenario = dataclasses.replace(
                    scenario, terrain=dataclasses.replace(terrain, seed=int(meta["seed"])))
        return scenario, f"attachment {name}"
    except (ScenarioError, ValueError, yaml.YAMLError) as err:
        raise ResimError(f"cannot re-simulate: the recorded scenario is invalid: {err}") from None


def recorded_result(reader) -> dict:
    """The run's result as recorded: the ``fcp_gait_ros.result`` record (summary), else the
    last ``/fcp/simulator/status`` message that carries a trajectory hash.  Keys (when
    known): ``trajectory_sha256``, ``ticks``, ``summary`` (dict), ``clock_wall_time_s``,
    ``source``."""
    out: dict = {}
    rec = reader.metadata().get(RESULT_METADATA)
    if rec:
        out["source"] = f"metadata '{RESULT_METADATA}'"
        if rec.get("summary"):
            try:
                out["summary"] = json.loads(rec["summary"])
            except ValueError:
                pass
        for key in ("trajectory_sha256",):
            if rec.get(key):
                out[key] = rec[key]
        for key in ("ticks", "clock_messages"):
            if rec.get(key):
                try:
                    out[key] = int(rec[key])
                except ValueError:
                    pass
        if rec.get("clock_wall_time_s"):
            out["clock_wall_time_s"] = float(rec["clock_wall_time_s"])
    if "trajectory_sha256" not in out or "ticks" not in out:
        status = last_sim_status(reader)
        if status:
            if status.get("trajectory_sha256") and "trajectory_sha256" not in out:
                out["trajectory_sha256"] = status["trajectory_sha256"]
                out["source"] = "/fcp/simulator/status"
            if "ticks" not in out and status.get("state") == "finished" and status.get("tick"):
                out["ticks"] = int(status["tick"])
            out.setdefault("status", status)
    return out


def last_sim_status(reader, topic: str = "/fcp/simulator/status") -> Optional[dict]:
    """The last simulator status message (JSON) of the bag, or None."""
    from fcp_gait_ros.bag.cdrmini import decode_string
    if topic not in reader.topics():
        return None
    last = None
    for m in reader.messages([topic]):
        try:
            st = json.loads(decode_string(m.data))
        except ValueError:
            continue
        if st.get("trajectory_sha256") or last is None or not last.get("trajectory_sha256"):
            last = st
    return last


def load_run_spec(reader) -> RunSpec:
    """(cfg, scenario, ticks) of the recorded run, from the bag alone."""
    path = reader.path
    meta = reader.metadata().get(METADATA_NAME)
    if meta is None:
        raise ResimError(f"{path}: no '{METADATA_NAME}' metadata record (not recorded by this "
                         "project); cannot re-simulate it")
    cfg = _parameters(meta, path)
    scenario, scen_source = _scenario(reader, meta, path)
    ticks, source = None, None
    if meta.get("ticks"):
        ticks, source = int(meta["ticks"]), "metadata"
    else:
        result = recorded_result(reader)
        if result.get("ticks"):
            ticks, source = int(result["ticks"]), result.get("source", "result")
        elif meta.get("duration_s"):
            ticks = max(1, int(round(float(meta["duration_s"]) / cfg.sim.control_dt_s)))
            source = "metadata duration_s"
    if ticks is None:
        raise ResimError(f"{path}: the bag does not say how many ticks the run had (no 'ticks' "
                         "or 'duration_s' metadata, no finished simulator status)")
    return RunSpec(cfg, scenario, ticks, source, scen_source, dict(meta))


# ------------------------------------------------------------------------------ the schedule
@dataclass
class RecordedSchedule:
    """The operator commands of a recorded run, as a DirectLoop schedule."""
    schedule: list              # [(tick, Command)], applied in order
    source: str                 # "/fcp/steering", "/fcp/teleop" (+ "/cmd_vel") or "none"
    steering: dict              # tick -> SteeringCommand (when recorded)
    notes: list                 # approximations made, for the report

    def words(self) -> str:
        """``forward@0 left@1000 ...``"""
        return " ".join(f"{_command_word(c)}@{t}" for t, c in self.schedule) or "-"


def _command_word(c) -> str:
    return c.name.lower()


def _chain(prev, final, n: int) -> list:
    """n commands, each different from the one before (starting after ``prev``), ending
    with ``final``: what the operator must have received for its sequence number to grow
    by n within one tick."""
    from fcp_gait_ros.core.messages import Command
    out = []
    cur = prev
    for i in range(n - 1):
        for c in Command:
            if c != cur and (i < n - 2 or c != final):
                out.append(c)
                cur = c
                break
    out.append(final)
    return out


def recorded_schedule(reader, cfg, steering_topic: str = "/fcp/steering",
                      teleop_topic: str = "/fcp/teleop", twist_topic: str = "/cmd_vel"
                      ) -> RecordedSchedule:
    """The schedule of a recorded run: from ``/fcp/steering`` (every change of
    ``sequence`` at tick k gives (k, command); a jump by more than one within a tick is
    rebuilt as a chain of commands), else from the teleop input: ``word@TICK`` at TICK, a
    plain word (or a /cmd_vel Twist) one tick after the ``/clock`` it was logged at
    (before the first ``/clock``: tick 0) -- an approximation the notes mention."""
    from fcp_gait_ros.core.allocation import parse_command
    from fcp_gait_ros.ros.cdr import decode_steering
    topics = reader.topics()
    initial = parse_command(cfg.operator.initial_command)
    if steering_topic in topics and topics[steering_topic].message_count:
        steering = {}
        for m in reader.messages([steering_topic]):
            s = decode_steering(m.data)
            steering[s.tick] = s
        schedule, notes = [], []
        prev_cmd, prev_seq = initial, 0
        for tick in sorted(steering):
            s = steering[tick]
            if not schedule and s.sequence == prev_seq:
                # the command in force from the start (a no-op for the operator; listed so
                # that the schedule names every command of the run)
                schedule.append((tick, s.command))
                if s.command != prev_cmd:
                    notes.append(f"the recorded steering starts with '{_command_word(s.command)}' "
                                 f"but operator.initial_command is '{_command_word(prev_cmd)}'")
            elif s.sequence != prev_seq:
                n = s.sequence - prev_seq
                if n >= 1 and not (n == 1 and s.command == prev_cmd):
                    for c in _chain(prev_cmd, s.command, n):
                        schedule.append((tick, c))
                    if n > 1:
                        notes.append(f"sequence jumped by {n} at tick {tick}: rebuilt as "
                                     f"{n} commands within that tick")
                else:
                    schedule.append((tick, s.command))
                    notes.append(f"unexpected sequence {s.sequence} after {prev_seq} at tick {tick}")
            elif s.command != prev_cmd:
                schedule.append((tick, s.command))
                notes.append(f"command changed without a new sequence number at tick {tick}")
            prev_cmd, prev_seq = s.command, s.sequence
        first = min(steering)
        if first != 0:
            notes.append(f"the recorded steering starts at tick {first}, not 0")
        return RecordedSchedule(schedule, steering_topic, steering, notes)
    # fallback: the teleop input
    from fcp_gait_ros.bag.cdrmini import decode_string
    from fcp_gait_ros.core.operator_logic import twist_to_command
    dt_ns = int(round(cfg.sim.control_dt_s * 1e9))
    items, notes, sources = [], [], []
    approx = 0
    wanted = [t for t in (teleop_topic, twist_topic) if t in topics]
    for i, m in enumerate(reader.messages(wanted)):
        plain_tick = 0 if m.log_time <= 0 else m.log_time // dt_ns + 1
        if m.topic == teleop_topic:
            text = decode_string(m.data).strip()
            word, at, tick_text = text.partition("@")
            try:
                command = parse_command(word)
            except ValueError:
                notes.append(f"ignored teleop input {text!r} (not a command)")
                continue
            if at:
                try:
                    tick = int(tick_text)
                except ValueError:
                    notes.append(f"ignored teleop input {text!r} (bad tick)")
                    continue
            else:
                tick, approx = plain_tick, approx + (plain_tick > 0)
        else:
            import struct
            if len(m.data) < 52:
                continue
            lx, = struct.unpack_from("<d", m.data, 4)
            az, = struct.unpack_from("<d", m.data, 44)
            try:
                command = twist_to_command(lx, az, cfg.operator.twist_deadband)
            except ValueError:
                continue
            tick, approx = plain_tick, approx + (plain_tick > 0)
        if m.topic not in sources:
            sources.append(m.topic)
        items.append((tick, i, command))
    items.sort()
    if approx:
        notes.append(f"{approx} live input(s) without a tick: taken to act one tick after the "
                     "/clock they were logged at (the graph does the same; a race can move them "
                     "by a tick)")
    return RecordedSchedule([(t, c) for t, _, c in items], " + ".join(sources) or "none", {},
                            notes)
