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
* :func:`load_bag`: a bag of the graph, as its
  :class:`~fcp_gait_ros.bag.recorded.RecordedRun` decodes it -- modes from ``/fcp/leg_*/command``, trunk paths
  from ``/fcp/trunk_poses`` (else from the legs' ``trunk_pose``), first legs' contact
  points from ``/fcp/leg_L1/state`` and ``/fcp/leg_R1/state``: the tip position (leg frame
  C_1^s) at the tick the leg's mode goes 3 -> 4, moved to the world with that state's
  ``trunk_pose`` and the leg frame of fcp_gait_ros.core.frames (origin (0, +-W, 0) in the
  trunk frame, axes ``leg_axes(side)``); phases from ``/fcp/teleop`` (when the bag is on
  the sim clock), else from the scenario stored in the bag.

Every problem is a :class:`~fcp_gait_ros.report.errors.ReportError` with one line.
Imports neither pybullet nor rclpy.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fcp_gait_ros.bag.errors import BagError
from fcp_gait_ros.bag.reader import MAGIC
from fcp_gait_ros.bag.recorded import TELEOP, TRUNK_POSES, RecordedRun
from fcp_gait_ros.core.allocation import COMMAND_WORDS
from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.frames import Side, leg_axes, leg_origin
from fcp_gait_ros.core.pose import quat_to_matrix
from fcp_gait_ros.core.scenario import ScenarioError, load_scenario
from fcp_gait_ros.report.errors import ReportError

__all__ = ["RunData", "load_input", "load_run_dir", "load_history", "load_bag",
           "leg_tip_to_world", "landings_from_modes", "close_phases", "HISTORY_FILE",
           "SUMMARY_FILE"]

HISTORY_FILE = "history.npz"
SUMMARY_FILE = "summary.json"
_HISTORY_KEYS = ("control_dt_s", "modes", "trunk_xyz", "landings", "phases")



@dataclass
class RunData:
    """One run, as the figures see it (module docstring)."""
    control_dt_s: float
    modes: np.ndarray
    trunk_xyz: np.ndarray
    trunk_ticks: np.ndarray
    landings: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    summary: dict | None = None
    source: str = ""
    scenario: str | None = None
    warnings: list = field(default_factory=list)
    heading_rad: np.ndarray | None = None          # the head's heading per tick (history only)
    heading_ref_rad: np.ndarray | None = None      # psi* per tick (history only)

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

def load_input(path, warn: Callable[[str], None] | None = None) -> RunData:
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
    if head == MAGIC:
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
            heading = np.asarray(z["heading_rad"], dtype=np.float64) if "heading_rad" in z.files else None
            reference = np.asarray(z["heading_ref_rad"], dtype=np.float64) if "heading_ref_rad" in z.files else None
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
                   landings=landings, phases=phases, source=str(p),
                   heading_rad=heading, heading_ref_rad=reference)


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


def load_bag(path, cfg=None, warn: Callable[[str], None] | None = None) -> RunData:
    """Modes, trunk paths, first legs' contact points and phases of a bag, from its
    :class:`~fcp_gait_ros.bag.recorded.RecordedRun`."""
    warnings: list[str] = []

    def _warn(text: str) -> None:
        warnings.append(text)
        if warn is not None:
            warn(text)

    p = Path(path)
    try:
        run = RecordedRun.read(p)
    except BagError as err:
        raise ReportError(str(err)) from None
    except OSError as err:
        raise ReportError(f"{p}: cannot read ({err.strerror})") from None
    for w in run.warnings:
        _warn(w)
    if not run.modes:
        raise ReportError(f"{p}: no /fcp/leg_*/command topics: not a bag of the FCP graph "
                          "(record it with fcp-bag record or fcp-launch --record)")
    if cfg is None and run.cfg is None and "parameters" in run.metadata:
        _warn(f"the bag's parameters are not usable ({run.problems['parameters']}); "
              "using the default configuration")
    cfg = cfg or run.cfg or load_config()
    n = max(int(leg[1:]) for leg in run.modes)
    if n != cfg.robot.segments:
        _warn(f"the bag has legs of {n} segments, the configuration {cfg.robot.segments}; "
              f"using {n}")
    ticks_seen = [k for by_tick in run.modes.values() for k in by_tick]
    if not ticks_seen:
        raise ReportError(f"{p}: the /fcp/leg_*/command topics hold no messages")
    dt = cfg.sim.control_dt_s
    if run.command_dt_s is not None and abs(run.command_dt_s - dt) > 1e-9:
        _warn(f"control period from the stamps ({run.command_dt_s:g} s) differs from the "
              f"configuration's ({dt:g} s); using the stamps")
        dt = run.command_dt_s
    modes = np.zeros((max(ticks_seen) + 1, 2 * n), dtype=np.int8)
    for leg, by_tick in run.modes.items():
        modes[list(by_tick), 2 * (int(leg[1:]) - 1) + Side(leg[0]).index] = list(by_tick.values())

    # first legs' states: contact points
    landings = []
    for side in (Side.LEFT, Side.RIGHT):
        leg, topic = f"{side.value}1", f"/fcp/leg_{side.value}1/state"
        want = landings_from_modes(modes[:, side.index]).tolist()
        if leg not in run.states:
            if want:
                _warn(f"{topic} not in the bag: no contact points of leg {leg}")
            continue
        states = run.states[leg]
        found = [k for k in want if k in states]
        for k in found:
            s = states[k]
            pt = leg_tip_to_world(s.tip_position, s.trunk_position, s.trunk_orientation, side,
                                  cfg.robot.half_width_m)
            landings.append({"tick": int(k), "segment": 1, "side": side.value,
                             "point": [float(v) for v in pt]})
        if len(found) < len(want):
            _warn(f"{topic}: {len(want) - len(found)} of {len(want)} landing states missing")
    landings.sort(key=lambda d: (d["tick"], d["side"]))

    # trunk paths: /fcp/trunk_poses, else the trunk pose in one leg's state of every segment
    if TRUNK_POSES in run.topics:
        rows = [(k, p[:, :3]) for k, p in sorted(run.trunk_poses.items()) if len(p) == n]
    else:
        legs = [next((f"{s}{seg}" for s in "LR" if f"{s}{seg}" in run.states), None)
                for seg in range(1, n + 1)]
        rows = []
        if all(legs):
            common = set.intersection(*(set(run.states[leg]) for leg in legs))
            rows = [(k, [run.states[leg][k].trunk_position for leg in legs]) for k in sorted(common)]
        else:
            _warn(f"{TRUNK_POSES} not in the bag (nor every segment's state): no trunk paths")
    trunk_xyz = np.array([xyz for _, xyz in rows], dtype=np.float64).reshape(-1, n, 3)

    # phases: /fcp/teleop on the sim clock, else the bag's scenario
    name, scen = run.metadata.get("scenario") or None, run.scenario
    if scen is None and name:
        try:
            scen = load_scenario(name)
        except ScenarioError:
            scen = None
    phases = [] if scen is None else [{"command": c.label, "t0_s": c.t, "t1_s": None}
                                      for c in scen.commands]
    name = name or (scen.name if scen is not None else None)
    if run.metadata.get("clock", "sim") == "sim":
        tele = [{"command": text.strip().lower(), "t0_s": round(t / 1e9, 6), "t1_s": None}
                for t, topic, text in run.inputs
                if topic == TELEOP and text.strip().lower() in COMMAND_WORDS]
        phases = tele or phases
    if min(ticks_seen) > 0:
        _warn(f"the bag starts at tick {min(ticks_seen)}: modes before it are unknown")
    return RunData(control_dt_s=dt, modes=modes, trunk_xyz=trunk_xyz,
                   trunk_ticks=np.array([k for k, _ in rows], dtype=np.int64),
                   landings=landings, phases=phases, summary=None, source=str(p),
                   scenario=name, warnings=warnings)
