"""What the figures need of a run, from a run folder or from an MCAP bag.

:class:`RunData` holds, in the leg order of fcp_gait_ros.core.lockstep (L1, R1, L2, R2, ...):

* ``modes`` (ticks x 2N int8): the control mode of every leg after tick k's transition
  (1-3 swing, 4 stance, 0 = not known, e.g. a message missing from a bag);
* ``trunk_xyz`` (S x N x 3) at ``trunk_ticks`` (S): trunk centres in the world frame
  ``odom``, segment 1 = head (every tick from a history, every 5 ticks from a bag's
  ``/fcp/trunk_poses``);
* ``landings``: ``{tick, segment, side, point}`` of the landings (mode 3 -> 4) with the tip
  centre in the world at that tick -- every leg's from a history, the first legs' from a
  bag;
* ``phases``: ``{command, t0_s, t1_s, ...}`` per teleop command.

Sources:

* :func:`load_run_dir` / :func:`load_history`: ``summary.json`` and ``history.npz`` as
  :class:`fcp_gait_ros.sim.run.SimulationRun` writes them (``fcp-launch --run-dir DIR``);
* :func:`load_bag`: a bag of the graph -- modes from ``/fcp/leg_*/command``, trunk paths
  from ``/fcp/trunk_poses`` (else from the legs' ``trunk_pose``), first legs' contact
  points from ``/fcp/leg_L1/state`` and ``/fcp/leg_R1/state``: the tip position (leg frame
  C_1^s) at the tick the leg's mode goes 3 -> 4, moved to the world with that state's
  ``trunk_pose`` and the leg frame of fcp_gait_ros.core.frames (origin (0, +-W, 0) in the
  trunk frame, axes ``leg_axes(side)``); phases from ``/fcp/teleop`` (when the bag is on
  the sim clock), else from the scenario stored in the bag.

Every problem is a :class:`~fcp_gait_ros.report.errors.ReportError` with one line.
Imports neither pybullet nor (except to decode a bag) rclpy.
"""
from __future__ import annotations

import json
import re
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from fcp_gait_ros.core.frames import Side, leg_axes, leg_origin
from fcp_gait_ros.core.pose import quat_to_matrix
from fcp_gait_ros.report.errors import ReportError

__all__ = ["RunData", "load_input", "load_run_dir", "load_history", "load_bag",
           "leg_tip_to_world", "landings_from_modes", "close_phases", "HISTORY_FILE",
           "SUMMARY_FILE"]

HISTORY_FILE = "history.npz"
SUMMARY_FILE = "summary.json"
_HISTORY_KEYS = ("control_dt_s", "modes", "trunk_xyz", "landings", "phases")

_COMMAND_TOPIC = re.compile(r"^/fcp/leg_([LR])(\d+)/command$")
_STATE_TOPIC = re.compile(r"^/fcp/leg_([LR])(\d+)/state$")
TRUNK_POSES = "/fcp/trunk_poses"
TELEOP = "/fcp/teleop"


@dataclass
class RunData:
    """One run, as the figures see it (module docstring)."""
    control_dt_s: float
    modes: np.ndarray
    trunk_xyz: np.ndarray
    trunk_ticks: np.ndarray
    landings: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    summary: Optional[dict] = None
    source: str = ""
    scenario: Optional[str] = None
    warnings: list = field(default_factory=list)

    @property
    def segments(self) -> int:
        if self.modes.ndim == 2 and self.modes.shape[1]:
            return self.modes.shape[1] // 2
        return int(self.trunk_xyz.shape[1]) if self.trunk_xyz.ndim == 3 else 0

    @property
    def ticks(self) -> int:
        return int(self.modes.shape[0])

    @property
    def duration_s(self) -> float:
        last = max(self.ticks, int(self.trunk_ticks[-1]) + 1 if len(self.trunk_ticks) else 0)
        return last * self.control_dt_s

    @property
    def trunk_t(self) -> np.ndarray:
        return self.trunk_ticks * self.control_dt_s

    @property
    def head_xy(self) -> np.ndarray:
        return self.trunk_xyz[:, 0, :2]

    def contact_points(self, segment: int = 1) -> dict:
        """{"L": (K, 3), "R": (K, 3)} world points of the landings of segment's legs, and
        the same keys + "_ticks" for their ticks."""
        out: dict = {}
        for side in ("L", "R"):
            rows = [d for d in self.landings if int(d["segment"]) == segment and d["side"] == side]
            rows.sort(key=lambda d: d["tick"])
            out[side] = np.array([d["point"] for d in rows], dtype=float).reshape(-1, 3)
            out[side + "_ticks"] = np.array([d["tick"] for d in rows], dtype=np.int64)
        return out

    def phase_list(self) -> list:
        """phases that began within the run, with t1_s filled in (the last one ends with
        the run)."""
        end = self.duration_s
        within = [p for p in self.phases if float(p["t0_s"]) < end - 1e-9] or list(self.phases[:1])
        out = close_phases(within, end)
        for ph in out:
            ph["t1_s"] = min(float(ph["t1_s"]), end) if end > 0 else ph["t1_s"]
        return out


def close_phases(phases, end_s: float) -> list:
    out = []
    for k, ph in enumerate(phases):
        ph = dict(ph)
        if ph.get("t1_s") is None:
            ph["t1_s"] = phases[k + 1]["t0_s"] if k + 1 < len(phases) else end_s
        out.append(ph)
    return out


# --------------------------------------------------------------------------- run folders

def load_input(path, warn: Optional[Callable[[str], None]] = None) -> RunData:
    """A run folder, a ``history.npz``, a ``summary.json`` (its folder) or a ``.mcap`` bag."""
    p = Path(path)
    if not p.exists():
        raise ReportError(f"{p}: no such file or directory")
    if p.is_dir():
        return load_run_dir(p)
    if p.suffix == ".mcap":
        return load_bag(p, warn=warn)
    if p.suffix == ".npz":
        return load_history(p)
    if p.name == SUMMARY_FILE:
        return load_run_dir(p.parent)
    with open(p, "rb") as f:
        head = f.read(8)
    if head == b"\x89MCAP0\r\n":
        return load_bag(p, warn=warn)
    raise ReportError(f"{p}: unknown input: expected a run folder (summary.json + history.npz), "
                      "a history.npz or an MCAP bag (.mcap)")


def load_run_dir(path) -> RunData:
    d = Path(path)
    if not d.is_dir():
        raise ReportError(f"{d}: not a folder")
    hist = d / HISTORY_FILE
    if not hist.is_file():
        what = "has summary.json but no" if (d / SUMMARY_FILE).is_file() else "has no"
        raise ReportError(f"{d}: not a run folder: it {what} {HISTORY_FILE} "
                          "(a run folder holds summary.json and history.npz)")
    summary = None
    if (d / SUMMARY_FILE).is_file():
        try:
            summary = json.loads((d / SUMMARY_FILE).read_text())
        except (OSError, ValueError) as err:
            raise ReportError(f"{d / SUMMARY_FILE}: not valid JSON ({err})") from None
        if not isinstance(summary, dict):
            raise ReportError(f"{d / SUMMARY_FILE}: expected a JSON object (the run summary)")
    data = load_history(hist)
    data.summary = summary
    data.source = str(d)
    if summary is not None:
        data.scenario = summary.get("scenario") or data.scenario
        if summary.get("phases") and not data.phases:
            data.phases = list(summary["phases"])
    return data


def load_history(path) -> RunData:
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in _HISTORY_KEYS if k not in z.files]
            if missing:
                raise ReportError(f"{p}: not a run history: missing {', '.join(missing)}")
            dt = float(z["control_dt_s"])
            modes = np.asarray(z["modes"], dtype=np.int8)
            trunk = np.asarray(z["trunk_xyz"], dtype=np.float64)
            landings = json.loads(str(z["landings"]))
            phases = json.loads(str(z["phases"]))
    except ReportError:
        raise
    except (OSError, ValueError, KeyError) as err:
        raise ReportError(f"{p}: cannot read the run history ({' '.join(str(err).split())})") from None
    if not dt > 0:
        raise ReportError(f"{p}: control_dt_s must be > 0, got {dt}")
    if modes.ndim != 2 or modes.shape[1] % 2:
        raise ReportError(f"{p}: modes must be ticks x 2N, got shape {modes.shape}")
    if trunk.size == 0:
        trunk = np.zeros((0, modes.shape[1] // 2, 3))
    if trunk.ndim != 3 or trunk.shape[2] != 3:
        raise ReportError(f"{p}: trunk_xyz must be ticks x N x 3, got shape {trunk.shape}")
    return RunData(control_dt_s=dt, modes=modes, trunk_xyz=trunk,
                   trunk_ticks=np.arange(trunk.shape[0], dtype=np.int64),
                   landings=landings, phases=phases, source=str(p))


# --------------------------------------------------------------------------- bags

def leg_tip_to_world(tip_leg, trunk_position, trunk_orientation, side, half_width: float) -> np.ndarray:
    """A tip position in the leg frame C_i^s -> world: p + R (leg_origin + leg_axes @ tip)."""
    side = side if isinstance(side, Side) else Side(side)
    r = quat_to_matrix(trunk_orientation)
    local = leg_origin(side, half_width) + leg_axes(side) @ np.asarray(tip_leg, dtype=float)
    return np.asarray(trunk_position, dtype=float) + r @ local


def landings_from_modes(modes_column: np.ndarray) -> np.ndarray:
    """Ticks k at which a leg's mode goes 3 -> 4 (mode of tick k-1 is 3, of tick k is 4)."""
    m = np.asarray(modes_column)
    if m.size < 2:
        return np.zeros(0, dtype=np.int64)
    return (np.nonzero((m[:-1] == 3) & (m[1:] == 4))[0] + 1).astype(np.int64)


def _leg_command_fields(data: bytes):
    """(tick, segment, side, mode) straight from the CDR bytes of a fcp_gait_msgs/LegCommand
    (little-endian CDR): header.stamp (8), frame_id (4 + n), align 8, tick (8), segment,
    side, align 8, 2 x float64[3], mode.  None if the bytes do not fit that layout."""
    if len(data) < 4 or data[1] != 1:
        return None
    n = struct.unpack_from("<I", data, 4 + 8)[0]
    pos = (12 + n + 7) & ~7
    end = pos + 16 + 48 + 2
    if len(data) - 4 < end:
        return None
    tick = struct.unpack_from("<Q", data, 4 + pos)[0]
    return tick, data[4 + pos + 8], data[4 + pos + 9], data[4 + pos + 64]


def _bag_config(meta: dict, warn):
    """The configuration the bag was recorded with (metadata 'parameters'), else the default."""
    from fcp_gait_ros.core.config import load_config
    text = meta.get("parameters")
    if text:
        try:
            with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
                f.write(text)
            try:
                return load_config(f.name)
            finally:
                Path(f.name).unlink(missing_ok=True)
        except Exception as err:   # noqa: BLE001 - any bad parameter text: fall back
            warn(f"the bag's parameters are not usable ({' '.join(str(err).split())}); "
                 "using the default configuration")
    return load_config()


def _bag_scenario_phases(reader, meta: dict, warn) -> tuple[Optional[str], list]:
    """(scenario name, phases without t1) from the scenario attached to or named in the bag."""
    from fcp_gait_ros.core.scenario import ScenarioError, load_scenario, parse_scenario
    import yaml
    name = meta.get("scenario") or None
    scen = None
    att = meta.get("scenario_file")
    names = [a[0] for a in reader.attachments()]
    candidates = ([att] if att in names else []) + [n for n in names if n.endswith((".yaml", ".yml"))]
    for n in candidates:
        try:
            scen = parse_scenario(yaml.safe_load(reader.attachment(n).decode("utf-8")), n)
            break
        except (ScenarioError, yaml.YAMLError, UnicodeDecodeError, KeyError):
            continue
    if scen is None and name:
        try:
            scen = load_scenario(name)
        except ScenarioError:
            scen = None
    if scen is None:
        return name, []
    return (name or scen.name), [{"command": c.command, "t0_s": c.t, "t1_s": None} for c in scen.commands]


def load_bag(path, cfg=None, warn: Optional[Callable[[str], None]] = None) -> RunData:
    """Reconstruct modes, trunk paths, first legs' contact points and phases from a bag."""
    from fcp_gait_ros.bag.errors import BagError
    from fcp_gait_ros.bag.reader import BagReader
    warnings: list[str] = []

    def _warn(text: str) -> None:
        warnings.append(text)
        if warn is not None:
            warn(text)

    p = Path(path)
    try:
        reader = BagReader(p)
    except BagError as err:
        raise ReportError(str(err)) from None
    except OSError as err:
        raise ReportError(f"{p}: cannot read ({err.strerror})") from None
    try:
        return _load_bag(reader, p, cfg, _warn, warnings)
    except BagError as err:
        raise ReportError(str(err)) from None
    finally:
        reader.close()


def _load_bag(reader, p: Path, cfg, warn, warnings) -> RunData:
    from rclpy.serialization import deserialize_message
    from fcp_gait_ros.bag.schema import get_message_class
    for w in reader.warnings:
        warn(w)
    topics = reader.topics()
    commands = {}
    for t in topics:
        m = _COMMAND_TOPIC.match(t)
        if m:
            commands[t] = (int(m.group(2)), Side(m.group(1)))
    if not commands:
        raise ReportError(f"{p}: no /fcp/leg_*/command topics: not a bag of the FCP graph "
                          "(record it with fcp-bag record or fcp-launch --record)")
    meta = reader.metadata().get("fcp_gait_ros", {})
    if cfg is None:
        cfg = _bag_config(meta, warn)
    n = max(seg for seg, _ in commands.values())
    if n != cfg.robot.segments:
        warn(f"the bag has legs of {n} segments, the configuration {cfg.robot.segments}; "
             f"using {n}")
    dt = cfg.sim.control_dt_s

    # modes: the fast CDR path, checked against rclpy's deserialiser on each topic's first message
    cls = get_message_class("fcp_gait_msgs/msg/LegCommand")
    checked: set = set()
    fast_ok = True
    rows: list[tuple[int, int, int]] = []
    dt_from_stamps = None
    for msg in reader.messages(list(commands)):
        fields = _leg_command_fields(msg.data) if fast_ok else None
        if msg.topic not in checked or fields is None:
            full = deserialize_message(msg.data, cls)
            ref = (full.tick, full.segment, full.side, full.mode)
            if fields != ref:
                fast_ok = False
            checked.add(msg.topic)
            fields = ref
        tick, seg, side, mode = fields
        if dt_from_stamps is None and tick > 0 and msg.data[1] == 1:
            sec, nsec = struct.unpack_from("<iI", msg.data, 4)
            dt_from_stamps = (sec * 1_000_000_000 + nsec) / tick / 1e9
        if 1 <= seg <= n and side in (0, 1):
            rows.append((int(tick), 2 * (seg - 1) + side, int(mode)))
    if not rows:
        raise ReportError(f"{p}: the /fcp/leg_*/command topics hold no messages")
    if dt_from_stamps is not None and abs(dt_from_stamps - dt) > 1e-9:
        warn(f"control period from the stamps ({dt_from_stamps:g} s) differs from the "
             f"configuration's ({dt:g} s); using the stamps")
        dt = dt_from_stamps
    arr = np.array(rows, dtype=np.int64)
    t0 = int(arr[:, 0].min())
    ticks = int(arr[:, 0].max()) + 1
    modes = np.zeros((ticks, 2 * n), dtype=np.int8)
    modes[arr[:, 0], arr[:, 1]] = arr[:, 2]
    dt_ns = int(round(dt * 1e9))

    # first legs' states: contact points
    w = cfg.robot.half_width_m
    landings = []
    state_cls = get_message_class("fcp_gait_msgs/msg/LegState")
    for side in (Side.LEFT, Side.RIGHT):
        topic = f"/fcp/leg_{side.value}1/state"
        j = side.index
        want = set(landings_from_modes(modes[:, j]).tolist())
        if topic not in topics:
            if want:
                warn(f"{topic} not in the bag: no contact points of leg {side.value}1")
            continue
        found = set()
        for msg in reader.messages(topic):
            s = deserialize_message(msg.data, state_cls)
            if s.tick in want and s.tick not in found:
                found.add(s.tick)
                q, o = s.trunk_pose.position, s.trunk_pose.orientation
                pt = leg_tip_to_world(np.asarray(s.tip_position), (q.x, q.y, q.z),
                                      (o.x, o.y, o.z, o.w), side, w)
                landings.append({"tick": int(s.tick), "segment": 1, "side": side.value,
                                 "point": [float(v) for v in pt]})
        if len(found) < len(want):
            warn(f"{topic}: {len(want) - len(found)} of {len(want)} landing states missing")
    landings.sort(key=lambda d: (d["tick"], d["side"]))

    # trunk paths
    trunk_ticks, trunk = [], []
    if TRUNK_POSES in topics:
        pa_cls = get_message_class("geometry_msgs/msg/PoseArray")
        for msg in reader.messages(TRUNK_POSES):
            m = deserialize_message(msg.data, pa_cls)
            if len(m.poses) != n:
                continue
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            trunk_ticks.append(int(round(ns / dt_ns)))
            trunk.append([(q.position.x, q.position.y, q.position.z) for q in m.poses])
    else:
        per_seg = {}
        for seg in range(1, n + 1):
            for side in (Side.LEFT, Side.RIGHT):
                t = f"/fcp/leg_{side.value}{seg}/state"
                if t in topics:
                    per_seg[seg] = t
                    break
        if len(per_seg) == n:
            series: dict[int, dict[int, tuple]] = {}
            for msg in reader.messages([per_seg[s] for s in range(1, n + 1)]):
                s = deserialize_message(msg.data, state_cls)
                q = s.trunk_pose.position
                series.setdefault(int(s.tick), {})[int(s.segment)] = (q.x, q.y, q.z)
            for k in sorted(series):
                if len(series[k]) == n:
                    trunk_ticks.append(k)
                    trunk.append([series[k][s] for s in range(1, n + 1)])
        else:
            warn(f"{TRUNK_POSES} not in the bag (nor every segment's state): no trunk paths")
    trunk_xyz = np.array(trunk, dtype=np.float64).reshape(-1, n, 3)
    order = np.argsort(np.array(trunk_ticks, dtype=np.int64), kind="stable")
    trunk_xyz = trunk_xyz[order]
    trunk_ticks_a = np.array(trunk_ticks, dtype=np.int64)[order]

    # phases: /fcp/teleop on the sim clock, else the bag's scenario
    name, phases = _bag_scenario_phases(reader, meta, warn)
    if TELEOP in topics and meta.get("clock", "sim") == "sim":
        from fcp_gait_ros.core.allocation import COMMAND_WORDS
        tele = []
        try:
            for msg, m in reader.decoded(TELEOP, warn=warn):
                word = str(m.data).strip().lower()
                if word in COMMAND_WORDS:
                    tele.append({"command": word, "t0_s": round(msg.log_time / 1e9, 6), "t1_s": None})
        except Exception as err:   # noqa: BLE001 - teleop is optional: keep the scenario's
            warn(f"{TELEOP}: not decodable ({' '.join(str(err).split())})")
            tele = []
        if tele:
            phases = tele
    if t0 > 0:
        warn(f"the bag starts at tick {t0}: modes before it are unknown")
    return RunData(control_dt_s=dt, modes=modes, trunk_xyz=trunk_xyz, trunk_ticks=trunk_ticks_a,
                   landings=landings, phases=phases, summary=None, source=str(p),
                   scenario=name, warnings=warnings)
