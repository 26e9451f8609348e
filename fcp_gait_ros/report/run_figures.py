"""The figures of one run (a run folder, a history.npz or an MCAP bag): what ``fcp-report
RUN_DIR`` draws and what the results page draws for each of its runs."""
from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.core.scenario import BoxTerrain, HeightfieldTerrain, ScenarioError, StairsTerrain, load_scenario
from fcp_gait_ros.report.errors import ReportError
from fcp_gait_ros.sim.progress import Progress
from fcp_gait_ros.sim.terrain import stairs_blocks

__all__ = ["REPO", "PROG", "make_figures", "quiet_pybullet_import", "default_gait_window",
           "snapshot_scenario", "terrain_regions"]

PROG = "fcp-report"
#: A gait diagram of a longer run shows this window (wider ones squeeze the stripes).
GAIT_WINDOW_S = 15.0

#: The repository root (a source checkout; an installed package has none above it).
REPO = Path(__file__).resolve().parents[2]


def quiet_pybullet_import() -> None:
    """Import pybullet with its 'pybullet build time' banner (printed on fd 2) suppressed."""
    if "pybullet" in sys.modules:
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        import pybullet  # noqa: F401
        return
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def default_gait_window(duration_s: float) -> tuple[float, float] | None:
    """The whole run up to 20 s; else 15 s from t = 5 s (past the start-up)."""
    if duration_s <= 20.0:
        return None
    t0 = 5.0
    return (t0, min(duration_s, t0 + GAIT_WINDOW_S))


def snapshot_scenario(data, override: str | None = None):
    """The scenario to re-run for snapshots: ``override``, else the run folder's
    scenario.yaml, else the shipped scenario the run names."""
    src = Path(data.source)
    candidates = [override] if override else []
    if not override:
        folder = src if src.is_dir() else src.parent
        if (folder / "scenario.yaml").is_file():
            candidates.append(str(folder / "scenario.yaml"))
        if data.scenario:
            candidates.append(data.scenario)
    if not candidates:
        raise ReportError(f"{src}: the run does not name its scenario; give --scenario NAME|FILE")
    try:
        return load_scenario(candidates[0])
    except ScenarioError as err:
        raise ReportError(str(err)) from None


def terrain_regions(terrain) -> list[tuple]:
    """Footprints (x0, y0, x1, y1, label) of a scenario's terrain for the xy figures."""
    if isinstance(terrain, StairsTerrain):
        half = terrain.width_m / 2.0
        label = f"stairs {'down ' if terrain.descending else ''}({terrain.steps} x {terrain.rise_m:g} m)"
        return [(x0, -half, x1, half, label) for x0, x1, _ in stairs_blocks(terrain)]
    if isinstance(terrain, BoxTerrain):
        (sx, sy, sz), (px, py) = terrain.size_m, terrain.position_m
        return [(px - sx / 2, py - sy / 2, px + sx / 2, py + sy / 2, f"box ({sz:g} m high)")]
    if isinstance(terrain, HeightfieldTerrain):
        lx, ly = terrain.size_m
        return [(terrain.start_x_m, -ly / 2, terrain.start_x_m + lx, ly / 2,
                 f"rough ground (\u00b1{terrain.amplitude_m:g} m, seed {terrain.seed})")]
    return []


def _regions_of(data) -> list[tuple]:
    """The terrain footprints of the run's scenario when it can be found, else none."""
    try:
        return terrain_regions(snapshot_scenario(data).terrain)
    except ReportError:
        return []


def make_figures(source, out_dir=None, *, frames=None, title: str | None = None,
                 gait_window: tuple[float, float] | None = None, snapshots: bool = False,
                 scenario: str | None = None, times: Sequence[float] | None = None,
                 dpi: int | None = None, warn: Callable[[str], None] | None = None,
                 progress: bool = False, config_path: str | None = None,
                 overlays: Sequence[str] = ()) -> list[Path]:
    """Write the figures of ``source`` (run folder, history or bag) into ``out_dir``.

    ``frames``: already rendered snapshots ((t, image) pairs) to compose into
    snapshots.png; ``snapshots=True`` renders them by re-running the scenario."""
    from fcp_gait_ros.report import figures as F  # imports matplotlib
    from fcp_gait_ros.report.data import load_input  # imports rosbags
    warn = warn or (lambda text: sys.stderr.write(f"{PROG}: warning: {text}\n"))
    data = load_input(source, warn=warn)
    src = Path(source)
    out = Path(out_dir) if out_dir is not None else (src if src.is_dir() else src.parent)
    kw = {} if dpi is None else {"dpi": dpi}
    name = title or data.scenario or src.stem
    written = []
    regions = _regions_of(data)
    contacts = data.contact_points(1)
    written.append(F.contacts_figure(
        data.head_xy, contacts["L"], contacts["R"], out / "contacts.png", head_t=data.trunk_t,
        phases=data.phase_list(), regions=regions,
        title=f"{name}: contact points of the first legs L1, R1 and the head path", **kw))
    if data.ticks == 0:
        warn(f"{data.source}: no modes: no gait diagram")
    else:
        window = gait_window if gait_window is not None else default_gait_window(data.ticks * data.control_dt_s)
        span = "" if window is None else f", {window[0]:g}–{window[1]:g} s"
        written.append(F.gait_figure(data.modes, data.control_dt_s, out / "gait.png", t_range=window,
                                     title=f"{name}: gait diagram{span}", **kw))
    if len(data.trunk_xyz) == 0:
        warn(f"{data.source}: no trunk poses: no paths figure")
    else:
        written.append(F.paths_figure(data.trunk_xyz, data.trunk_t, out / "paths.png", regions=regions,
                                      title=f"{name}: trunk paths of the {data.segments} segments", **kw))
    if data.heading_rad is not None and data.heading_ref_rad is not None and len(data.heading_rad):
        t = np.arange(len(data.heading_rad)) * data.control_dt_s
        written.append(F.heading_figure(t, data.heading_rad, data.heading_ref_rad, out / "heading.png",
                                        phases=data.phase_list(),
                                        title=f"{name}: heading and desired heading ψ*", **kw))
    recorded = (src if src.is_dir() else src.parent) / "snapshots.npz"
    if frames is None and not snapshots and recorded.is_file():
        frames = _recorded_frames(recorded, warn)
    if frames is None and snapshots:
        quiet_pybullet_import()
        from fcp_gait_ros.report.snapshots import default_times, render_snapshots  # imports pybullet
        scen = snapshot_scenario(data, scenario)
        cfg = load_config(config_path, overlays=overlays)
        times = list(times) if times else default_times(data.duration_s or scen.duration_s)
        sys.stderr.write(f"{PROG}: re-running {scen.name} (direct layout) to {max(times):g} s "
                         "for the snapshots\n")
        res = render_snapshots(cfg, scen, times, recorded_summary=data.summary,
                               progress=Progress(max(times), label=scen.name) if progress else None)
        snap_name = title or scen.name
        if res.matches_recorded is False:
            warn("the re-run's trajectory differs from the recorded run's (code or "
                 "configuration changed since): the snapshots show the re-run")
        frames = res.frames
    else:
        snap_name = name
    if frames:
        written.append(F.snapshots_figure(frames, out / "snapshots.png",
                                          title=f"{snap_name}: snapshots, side camera", **kw))
    return written


def _recorded_frames(path: Path, warn: Callable[[str], None]):
    """The (t, image) frames the simulator rendered during the run (fcp-launch
    --snapshot-times), or None with a warning when the file cannot be read."""
    try:
        with np.load(path) as data:
            return [(float(t), img) for t, img in zip(data["times_s"], data["images"])]
    except (OSError, ValueError, KeyError) as exc:
        warn(f"{path}: unreadable snapshots ({type(exc).__name__}: {exc}); none drawn")
        return None
