"""Rendered snapshots of a run (the analogue of Fig. 12): PyBullet's headless TinyRenderer.

A finished run has no PyBullet state, so snapshots are rendered while a run goes on, by
:class:`fcp_gait_ros.sim.camera.SnapshotObserver` (``fcp-launch --snapshot-times``, in
every layout, into RUN_DIR/snapshots.npz); :func:`render_snapshots` re-runs a scenario
for a run that was made without them.  The
direct layout is deterministic (docs/simulation.md), so a re-run with the same code and
configuration is the recorded run; :func:`render_snapshots` says whether the trajectory
hash matched.

Rendering reads the world and never changes it: a run with snapshots gives the same
trajectory as one without (test/test_report.py checks it).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from fcp_gait_ros.sim.camera import Camera
from fcp_gait_ros.sim.progress import Progress
from fcp_gait_ros.sim.run import run_scenario

__all__ = ["SnapshotRun", "render_snapshots", "default_times", "climb_times"]


def default_times(duration_s: float, count: int = 6) -> list[float]:
    """``count`` evenly spaced times from 0 to the end of the run."""
    if count <= 1:
        return [0.0]
    return [round(duration_s * k / (count - 1), 3) for k in range(count)]


#: the stairs' snapshots span the first this many seconds of a run: the climb (the
#: shipped configuration has every trunk on top by 32.3 s); later the body walks out of frame
CLIMB_WINDOW_S = 40.0


def climb_times(duration_s: float, count: int = 6) -> list[float]:
    """``count`` snapshot times of a stairs run: evenly spaced over its first CLIMB_WINDOW_S."""
    return default_times(min(duration_s, CLIMB_WINDOW_S), count)


@dataclass
class SnapshotRun:
    frames: list
    summary: dict
    matches_recorded: bool | None    # None: nothing to compare with


def render_snapshots(cfg, scenario, times_s: Sequence[float], *, camera: Camera | None = None,
                     recorded_summary: dict | None = None,
                     progress: Progress | None = None) -> SnapshotRun:
    """Run ``scenario`` in the direct layout up to the last of ``times_s`` and render the
    frames; compare the trajectory with ``recorded_summary`` when it has as many ticks."""
    if not times_s:
        raise ValueError("no snapshot times")
    if any(not (t >= 0 and math.isfinite(t)) for t in times_s):
        raise ValueError(f"snapshot times must be >= 0, got {list(times_s)}")
    dt = cfg.sim.control_dt_s
    run_ticks = max(int(round(max(times_s) / dt)), 1)
    hooks = []
    if camera is not None:
        def use_camera(run, loop):
            run.snapshots.camera = camera
        hooks.append(use_camera)
    result = run_scenario(cfg, scenario, ticks=run_ticks, keep_history=False, snapshot_times=times_s,
                          hooks=hooks, progress=progress)
    summary = result.summary
    match = None
    if recorded_summary and recorded_summary.get("trajectory_sha256") and \
            abs(float(recorded_summary.get("sim_time_s", -1)) - summary["sim_time_s"]) < dt / 2:
        match = recorded_summary["trajectory_sha256"] == summary["trajectory_sha256"]
    return SnapshotRun(result.frames, summary, match)
