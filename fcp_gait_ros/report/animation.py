"""The moving picture of a run: ``fcp-report RUN_DIR --animation`` -> RUN_DIR/animation.gif.

The frames come from the run itself: the simulator of every layout renders them during the
run with ``fcp-launch --animation [FPS]`` (sim/animation.py, RUN_DIR/animation.npz).  A run
made without them is re-run in the direct layout with the same scenario (deterministic:
the same code and parameters give the same run, and the trajectory hash says whether it
did), as ``--snapshots`` does.

Encoding (Pillow): the sim time is stamped on each frame; every frame is mapped to one
palette of :data:`GIF_COLOURS` colours computed once from a few frames of the run (the
renders have few colours; one shared palette avoids per-frame colour tables and flicker);
Pillow writes only the rectangle that changed from the previous frame.  ``speed`` plays
the run faster than real time by dropping frames (a GIF frame shorter than 20 ms is shown
at 100 ms by browsers, so no frame is shorter than :data:`MIN_FRAME_MS`).  An MP4 is
written instead when asked for and an ``ffmpeg`` executable is on PATH.
"""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fcp_gait_ros.core.config import load_config
from fcp_gait_ros.report.data import load_input
from fcp_gait_ros.report.errors import ReportError
from fcp_gait_ros.report.run_figures import PROG, quiet_pybullet_import, snapshot_scenario
from fcp_gait_ros.sim.progress import Progress

__all__ = ["AnimationFile", "encode_gif", "encode_mp4", "make_animation", "frame_plan", "GIF_COLOURS",
           "MIN_FRAME_MS"]

GIF_COLOURS = 64
MIN_FRAME_MS = 50


@dataclass
class AnimationFile:
    path: Path
    frames: int
    frame_ms: int
    size: tuple[int, int]               # (width, height)
    rerun: bool                         # True: rendered by a re-run (no animation.npz)
    matches_recorded: bool | None = None


def frame_plan(count: int, fps: float, speed: float) -> tuple[list[int], int]:
    """(indices of the frames kept, duration of each shown frame [ms]) for ``count`` frames
    rendered at ``fps`` per sim second, played ``speed`` times faster than real time."""
    if not speed > 0:
        raise ReportError(f"--animation-speed must be > 0, got {speed:g}")
    ms = 1000.0 / (fps * speed)
    step = max(1, math.ceil(MIN_FRAME_MS / ms - 1e-9))
    return list(range(0, count, step)), int(round(step * ms / 10.0)) * 10


def _stamp(image: np.ndarray, text: str, font) -> Image.Image:
    im = Image.fromarray(image)
    draw = ImageDraw.Draw(im)
    x0, y0, x1, y1 = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((x0 - 3, y0 - 2, x1 + 3, y1 + 2), fill=(255, 255, 255))
    draw.text((6, 4), text, fill=(0, 0, 0), font=font)
    return im


def _font(height: int):
    try:
        return ImageFont.load_default(size=max(10, height // 18))
    except TypeError:                  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _label(t: float, title: str) -> str:
    return f"{title}  t = {t:5.1f} s" if title else f"t = {t:5.1f} s"


def encode_gif(times: Sequence[float], images: Sequence[np.ndarray], path: Path, *, fps: float,
               speed: float = 1.0, title: str = "") -> AnimationFile:
    """Write an animated GIF of the frames (sim time stamped on each); see the module docstring."""
    if not images:
        raise ReportError("no frames to animate")
    keep, frame_ms = frame_plan(len(images), fps, speed)
    font = _font(images[0].shape[0])
    frames = [_stamp(images[i], _label(times[i], title), font) for i in keep]
    # one palette for the whole GIF, from frames spread over the run
    samples = [frames[i] for i in sorted({0, len(frames) // 3, 2 * len(frames) // 3, len(frames) - 1})]
    w, h = frames[0].size
    montage = Image.new("RGB", (w, h * len(samples)))
    for k, im in enumerate(samples):
        montage.paste(im, (0, k * h))
    palette = montage.quantize(colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    indexed = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in frames]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    indexed[0].save(path, save_all=True, append_images=indexed[1:], duration=frame_ms, loop=0,
                    optimize=False)
    return AnimationFile(path, len(indexed), frame_ms, (w, h), rerun=False)


def encode_mp4(times: Sequence[float], images: Sequence[np.ndarray], path: Path, *, fps: float,
               speed: float = 1.0, title: str = "") -> AnimationFile:
    """Write an H.264 MP4 through the ``ffmpeg`` executable (ReportError if there is none)."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise ReportError("no ffmpeg on PATH for an MP4; write the GIF instead (--animation-format gif)")
    if not images:
        raise ReportError("no frames to animate")
    h, w = images[0].shape[:2]
    rate = fps * speed
    font = _font(h)
    cmd = [exe, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", f"{rate:g}", "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    for t, image in zip(times, images):
        proc.stdin.write(np.asarray(_stamp(image, _label(t, title), font)).tobytes())
    _, err = proc.communicate()
    if proc.returncode != 0:
        raise ReportError(f"ffmpeg failed: {err.decode(errors='replace').strip()[:300]}")
    return AnimationFile(Path(path), len(images), int(round(1000 / rate)), (w, h), rerun=False)


def _window(times, images, window: tuple[float, float] | None):
    if window is None:
        return list(times), list(images)
    t0, t1 = window
    kept = [(t, im) for t, im in zip(times, images) if t0 - 1e-9 <= t <= t1 + 1e-9]
    if not kept:
        raise ReportError(f"no frames within {t0:g}-{t1:g} s (the run has {times[0]:g}-{times[-1]:g} s)")
    return [t for t, _ in kept], [im for _, im in kept]


def make_animation(source, out_dir=None, *, speed: float = 1.0, window: tuple[float, float] | None = None,
                   fmt: str = "gif", fps: float | None = None, scenario: str | None = None,
                   config_path: str | None = None, overlays: Sequence[str] = (), title: str | None = None,
                   progress: bool = False, warn: Callable[[str], None] | None = None) -> AnimationFile:
    """animation.gif (or .mp4) of a run folder: its animation.npz, else a direct re-run."""
    quiet_pybullet_import()
    # imported after quiet_pybullet_import: sim/ loads pybullet, whose banner it suppresses
    from fcp_gait_ros.sim.animation import DEFAULT_FPS, read_frames  # imports pybullet
    src = Path(source)
    folder = src if src.is_dir() else src.parent
    out = Path(out_dir) if out_dir is not None else folder
    recorded = folder / "animation.npz"
    rerun, match = False, None
    if recorded.is_file():
        try:
            times, images, rate = read_frames(recorded)
        except (OSError, ValueError, KeyError) as exc:
            raise ReportError(f"{recorded}: unreadable animation frames ({type(exc).__name__}: {exc})") from None
        name = title or _scenario_name(folder)
    else:
        times, images, rate, name, match = _rerun(source, window, fps or DEFAULT_FPS, scenario, config_path,
                                                  overlays, progress)
        name = title or name
        rerun = True
        if match is False and warn is not None:
            warn("the re-run's trajectory differs from the recorded run's (code or configuration changed "
                 "since): the animation shows the re-run")
    times, images = _window(times, images, window)
    encoder = encode_mp4 if fmt == "mp4" else encode_gif
    result = encoder(times, images, out / f"animation.{fmt}", fps=rate, speed=speed, title=name or "")
    result.rerun, result.matches_recorded = rerun, match
    return result


def _scenario_name(folder: Path) -> str:
    try:
        return json.loads((folder / "summary.json").read_text()).get("scenario", "")
    except (OSError, ValueError):
        return ""


def _rerun(source, window, fps, scenario, config_path, overlays, progress):
    """Render the frames by re-running the run's scenario (direct layout) to the end of the
    window (or of the run)."""
    quiet_pybullet_import()
    # imported after quiet_pybullet_import: they load pybullet, whose banner it suppresses
    from fcp_gait_ros.sim.run import run_scenario  # imports pybullet
    data = load_input(source)
    scen = snapshot_scenario(data, scenario)
    cfg = load_config(config_path, overlays=overlays)
    dt = cfg.sim.control_dt_s
    end = window[1] if window is not None else (data.duration_s or scen.duration_s)
    ticks = max(1, int(round(end / dt)))
    sys.stderr.write(f"{PROG}: no animation.npz: re-running {scen.name} (direct layout) to {end:g} s "
                     "for the animation\n")
    result = run_scenario(cfg, scen, ticks=ticks, keep_history=False, animation_fps=fps,
                          progress=Progress(ticks * dt, label=scen.name) if progress else None)
    times, images = result.run.animation.decoded()
    recorded = data.summary or {}
    match = None
    if recorded.get("trajectory_sha256") and \
            abs(float(recorded.get("sim_time_s", -1)) - result.summary["sim_time_s"]) < dt / 2:
        match = recorded["trajectory_sha256"] == result.summary["trajectory_sha256"]
    return times, images, result.run.animation.fps, scen.name, match
