"""The run summary of a recorded run, computed from the messages in the bag (``fcp-bag info``).

:func:`compute_summary` derives, from the bag's :class:`~fcp_gait_ros.bag.recorded.RecordedRun`,
the head trunk's distance, lateral offset and heading change, falls (a trunk upside down, or
a trunk lying on the terrain for ``sim.falls.FALL_CONTACT_S``, its corners within
:data:`GROUND_TOUCH_M` of it taken as its contacts: an estimate, the simulator checks
PyBullet's contacts), the steps per leg (landings, mode 3 -> 4), the duration, the commands and
the wall time; :func:`run_summary` formats it, saying where the simulator's own summary in
the bag agrees (docs/bags.md, "The run summary of fcp-bag info").  No rclpy, no pybullet.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from fcp_gait_ros.bag.recorded import TRUNK_POSES, RecordedRun
from fcp_gait_ros.core.pose import quat_to_matrix, wrap_angle, yaw_of
from fcp_gait_ros.sim.falls import FALL_CONTACT_S, lies, z_axis_down
from fcp_gait_ros.sim.terrain import height_at, heightfield_grid

__all__ = ["compute_summary", "run_summary", "GROUND_TOUCH_M"]

#: a trunk corner closer than this to the terrain counts as touching it [m]
GROUND_TOUCH_M = 0.002


def _head_path(run: RecordedRun) -> tuple[np.ndarray | None, str]:
    """(ticks x 8 array: tick, x y z qx qy qz qw of the head trunk) and its source."""
    states = run.states.get("L1")
    if states:
        rows = [(k, *states[k].trunk_position, *states[k].trunk_orientation) for k in sorted(states)]
        return np.array(rows, dtype=np.float64), "/fcp/leg_L1/state"
    if run.trunk_poses:
        rows = [(k, *p[0]) for k, p in sorted(run.trunk_poses.items())]
        return np.array(rows, dtype=np.float64), TRUNK_POSES
    return None, "none"


def _falls(poses: dict[int, np.ndarray], cfg, scenario, dt: float) -> dict:
    """Upside-down trunks, trunks lying on the terrain (sim.falls) and the smallest
    trunk-ground clearance over the samples."""
    out: dict = {"samples": len(poses), "fallen": False, "reason": None, "min_clearance_m": None}
    ticks = sorted(poses)
    arr = np.stack([poses[k] for k in ticks])            # S x N x 7
    if not np.all(np.isfinite(arr)):
        s = int(np.nonzero(~np.all(np.isfinite(arr), axis=(1, 2)))[0][0])
        return {**out, "fallen": True, "reason": f"non-finite trunk pose at t={ticks[s] * dt:.2f} s"}
    R = np.array([[quat_to_matrix(q) for q in sample] for sample in arr[..., 3:]])  # S x N x 3 x 3
    events = []
    upside = z_axis_down(R)                              # S x N (sim.falls)
    if upside.any():
        s = int(np.argmax(upside.any(axis=1)))
        events.append((s, f"trunk {int(np.argmax(upside[s])) + 1} upside down at t={ticks[s] * dt:.2f} s"))
    if cfg is not None:
        t = cfg.robot.trunk
        corners = np.array(list(itertools.product((-1, 1), repeat=3))) * \
            np.array([t.depth_m, t.width_m, t.height_m]) / 2.0
        world = np.einsum("snij,cj->snci", R, corners) + arr[..., None, :3]   # S x N x 8 x 3
        ground = np.zeros(world.shape[:3])
        terrain = getattr(scenario, "terrain", None)
        if terrain is not None and terrain.type != "flat":
            grid = heightfield_grid(terrain) if terrain.type == "heightfield" else None
            ground = np.array([height_at(terrain, float(a), float(b), grid)
                               for a, b in world[..., :2].reshape(-1, 2)]).reshape(world.shape[:3])
        gaps = world[..., 2] - ground                                           # S x N x 8
        out["min_clearance_m"] = float(gaps.min())
        # lying (sim.falls): the corners touching are spread along the trunk's depth
        touching = gaps < GROUND_TOUCH_M
        spread = (np.where(touching, corners[:, 0], -np.inf).max(axis=2)
                  - np.where(touching, corners[:, 0], np.inf).min(axis=2))      # S x N
        lying = touching.any(axis=2) & lies(spread, t.depth_m)
        fell = _lay_for(lying, np.asarray(ticks) * dt, FALL_CONTACT_S)
        if fell is not None:
            s, n, since = fell
            events.append((s, f"trunk{n + 1} lay on the ground for {FALL_CONTACT_S} s "
                              f"(from t={since:.2f} s)"))
    if events:
        out.update(fallen=True, reason=min(events)[1])
    return out


def _lay_for(lying: np.ndarray, times: np.ndarray, duration_s: float):
    """(sample, trunk, since) of the first sample at which a trunk has lain (``lying``,
    samples x trunks) in every sample for ``duration_s`` (``times`` of the samples [s]);
    None if none did."""
    since = np.full(lying.shape[1], np.nan)
    for s, row in enumerate(lying):
        since = np.where(row, np.where(np.isnan(since), times[s], since), np.nan)
        done = np.nonzero(times[s] - since >= duration_s - 1e-9)[0]
        if done.size:
            return s, int(done[0]), float(since[done[0]])
    return None


def _landings(modes: list) -> int:
    return sum(1 for a, b in zip(modes, modes[1:]) if a == 3 and b == 4)


def compute_summary(bag) -> dict:
    """The run summary from the recorded messages of a bag (a path, a BagReader or a
    RecordedRun); keys below, None where not derivable."""
    run = bag if isinstance(bag, RecordedRun) else RecordedRun.read(bag)
    cfg, scenario, dt = run.cfg, run.scenario, run.control_dt_s
    out: dict = {"scenario": getattr(scenario, "name", None) or run.metadata.get("scenario"),
                 "terrain": getattr(getattr(scenario, "terrain", None), "type", None),
                 "control_dt_s": dt, "ticks": run.clock_ticks}
    out["sim_time_s"] = round(out["ticks"] * dt, 6) if out["ticks"] else run.duration_s
    out["commands"], out["commands_source"] = None, None
    if cfg is not None:
        sched = run.schedule()
        out["commands"] = sched.words() if sched.schedule else None
        out["commands_source"] = sched.source
    # head trunk path
    path, out["pose_source"] = _head_path(run)
    if path is not None and len(path):
        p0, p1 = path[0], path[-1]
        h0 = yaw_of(p0[4:8])
        d = p1[1:3] - p0[1:3]
        out["forward_m"] = round(float(d[0] * math.cos(h0) + d[1] * math.sin(h0)), 4)
        out["lateral_m"] = round(float(-d[0] * math.sin(h0) + d[1] * math.cos(h0)), 4)
        yaws = [yaw_of(row[4:8]) for row in path]
        heading = sum(wrap_angle(b - a) for a, b in zip(yaws, yaws[1:]))   # unwrapped tick by tick
        out["heading_change_deg"] = round(math.degrees(heading), 3)
        out["pose_ticks"] = (int(p0[0]), int(p1[0]))
    else:
        out.update(forward_m=None, lateral_m=None, heading_change_deg=None, pose_ticks=None)
    out["falls"] = _falls(run.trunk_poses, cfg, scenario, dt) if run.trunk_poses else None
    # steps: landings (mode 3 -> 4) in the recorded modes of each leg
    out["steps_per_leg"] = {leg: _landings([by_tick[k] for k in sorted(by_tick)])
                            for leg, by_tick in run.modes.items()} or None
    # wall time
    result = run.result
    summary = result.get("summary")
    out["recorded_summary"] = summary
    out["trajectory_sha256"] = result.get("trajectory_sha256")
    out["wall_time_s"] = out["rtf"] = None
    if summary and summary.get("wall_time_s"):
        out["wall_time_s"], out["rtf"] = summary["wall_time_s"], summary.get("rtf")
        out["wall_source"] = "simulator summary"
    elif result.get("clock_wall_time_s") and result.get("clock_messages", 0) > 1:
        wall = result["clock_wall_time_s"]
        out["wall_time_s"] = round(wall, 3)
        out["rtf"] = round((result["clock_messages"] - 1) * dt / wall, 3) if wall > 0 else None
        out["wall_source"] = "recorder, first to last /clock"
    return out


def _agree(ours, theirs, tol) -> str:
    if ours is None or theirs is None:
        return ""
    return "agrees" if abs(ours - theirs) <= tol else f"simulator summary: {theirs}"


def run_summary(bag) -> list[str]:
    """Lines of the "Run summary" section of ``fcp-bag info``."""
    s = compute_summary(bag)
    lines = []
    scen = s["scenario"] or "unknown"
    lines.append(f"scenario:        {scen}" + (f" ({s['terrain']} terrain)" if s["terrain"] else ""))
    if s["ticks"]:
        lines.append(f"sim time:        {s['sim_time_s']:.2f} s ({s['ticks']} ticks of "
                     f"{s['control_dt_s']} s on /clock)")
    if s["commands"]:
        lines.append(f"commands:        {s['commands']} (from {s['commands_source']})")
    rec = s["recorded_summary"] or {}
    if s["forward_m"] is not None:
        note = _agree(s["forward_m"], rec.get("forward_m"), 1e-3)
        lines.append(f"distance:        {s['forward_m']:+.3f} m along the initial heading, lateral "
                     f"{s['lateral_m']:+.3f} m (head trunk, {s['pose_source']}" + (f"; {note}" if note else "") + ")")
        note = _agree(s["heading_change_deg"], rec.get("heading_change_deg"), 0.05)
        lines.append(f"heading change:  {s['heading_change_deg']:+.1f} deg" + (f" ({note})" if note else ""))
    f = s["falls"]
    if f is not None:
        if f["fallen"]:
            text = f"FALLEN: {f['reason']}"
        else:
            text = "none: no trunk upside down"
            if f["min_clearance_m"] is not None:
                text += f", lowest trunk corner {f['min_clearance_m'] * 1000:.0f} mm above the terrain"
        text += f" ({f['samples']} samples of /fcp/trunk_poses"
        if "fallen" in rec:
            text += ("; agrees" if bool(rec["fallen"]) == f["fallen"]
                     else f"; simulator summary: fallen {rec['fallen']}, {rec.get('fallen_reason')}")
        lines.append(f"falls:           {text})")
    steps = s["steps_per_leg"]
    if steps:
        values = list(steps.values())
        text = f"min {min(values)}, max {max(values)}, total {sum(values)} over {len(values)} legs"
        r = rec.get("steps_per_leg")
        if isinstance(r, dict) and "min" in r:
            text += (" (agrees)" if (r["min"], r["max"]) == (min(values), max(values))
                     else f" (simulator summary: min {r['min']}, max {r['max']})")
        lines.append(f"steps per leg:   {text}")
    if s["wall_time_s"]:
        lines.append(f"wall time:       {s['wall_time_s']:.2f} s, RTF {s['rtf']} ({s['wall_source']})")
    if s["trajectory_sha256"]:
        lines.append(f"trajectory:      {s['trajectory_sha256']} (fcp-bag resim checks it)")
    return lines
