"""Frames of a moving picture of a run, rendered during the run (``fcp-launch --animation``).

:class:`AnimationObserver` is a tick observer like :class:`fcp_gait_ros.sim.camera.SnapshotObserver`:
every ``period_ticks`` ticks it renders the world (the state of tick k, before the step) with
PyBullet's headless TinyRenderer through a camera that follows the body (target: the mean
trunk position; an oblique view from behind the robot's left, so a turn and a climb both
stay in view).  The run of every layout uses it (:class:`fcp_gait_ros.sim.run.SimulationRun`)
and writes the frames into RUN_DIR/animation.npz; :mod:`fcp_gait_ros.report.animation`
stamps the sim time on each frame and encodes the GIF.

Each frame is kept zlib-compressed (level 1) as soon as it is rendered: a 120 s run at
5 frames/s is 600 frames of 480 x 270 x 3 bytes, 233 MB raw, against about 10 MB
compressed (measured: 17 KB a frame; the renders are mostly flat colour).  A frame costs
about 0.1-0.25 s of TinyRenderer on one core (measured here, with shadows): in a ROS layout
that is simulator time on the lockstep's critical path, hence the low default rate.  Rendering reads the world and never
changes it: a run with an animation gives the same trajectory as one without
(test/test_viz_animation.py).
"""
from __future__ import annotations

import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from fcp_gait_ros.sim.camera import Camera, render

__all__ = ["AnimationObserver", "animation_camera", "period_ticks", "write_frames", "read_frames",
           "DEFAULT_FPS", "FRAME_WIDTH", "FRAME_HEIGHT"]

#: Frames per second of sim time (fcp-launch --animation without a value).
DEFAULT_FPS = 5.0
FRAME_WIDTH, FRAME_HEIGHT = 480, 270


def animation_camera(width: int = FRAME_WIDTH, height: int = FRAME_HEIGHT) -> Camera:
    """The following camera: from behind the robot's left (yaw -35 deg), 28 deg down, a view
    about 5 m wide at the body, target at the mean trunk position."""
    return Camera(target=(0.0, 0.0, 0.25), distance=5.0, yaw_deg=-35.0, pitch_deg=-28.0,
                  fov_deg=40.0, width=width, height=height, follow=True)


def period_ticks(fps: float, control_dt_s: float) -> int:
    """Ticks between two frames at ``fps`` frames per second of sim time (at least 1)."""
    if not fps > 0:
        raise ValueError(f"animation frames per second must be > 0, got {fps}")
    return max(1, int(round(1.0 / (fps * control_dt_s))))


class AnimationObserver:
    """Tick observer (lockstep.TickObserver) rendering ``sim`` every ``period`` ticks.

    ``frames`` (sim time [s], compressed bytes) in tick order; ``shape`` (H, W, 3)."""

    def __init__(self, sim, fps: float, control_dt_s: float, camera: Camera | None = None):
        self.sim, self.dt = sim, control_dt_s
        self.period = period_ticks(fps, control_dt_s)
        self.camera = camera if camera is not None else animation_camera()
        self.shape = (self.camera.height, self.camera.width, 3)
        self.frames: list[tuple[float, bytes]] = []

    @property
    def fps(self) -> float:
        return 1.0 / (self.period * self.dt)

    def decoded(self) -> tuple[list[float], list[np.ndarray]]:
        """(times [s], H x W x 3 uint8 images) of the frames rendered so far."""
        return ([t for t, _ in self.frames],
                [np.frombuffer(zlib.decompress(b), dtype=np.uint8).reshape(self.shape) for _, b in self.frames])

    def __call__(self, tick: int, states, commands) -> None:
        if tick % self.period:
            return
        poses = self.sim.trunk_poses()[:, :3]
        cam = self.camera
        if cam.follow:                          # follow the body's height too (stairs)
            cam = replace(cam, target=(0.0, 0.0, float(poses[:, 2].mean())))
        image = render(self.sim.client, cam, poses)
        self.frames.append((round(tick * self.dt, 3), zlib.compress(image.tobytes(), 1)))


def write_frames(path: Path, observer: AnimationObserver) -> bool:
    """The observer's frames as an .npz (``times_s``, ``shape``, ``fps``, ``offsets``,
    ``data``: the compressed frames one after another); False when there are none."""
    if not observer.frames:
        return False
    sizes = [len(b) for _, b in observer.frames]
    np.savez(path, times_s=np.array([t for t, _ in observer.frames]),
             shape=np.array(observer.shape), fps=np.array(observer.fps),
             offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
             data=np.frombuffer(b"".join(b for _, b in observer.frames), dtype=np.uint8))
    return True


def read_frames(path: Path) -> tuple[list[float], list[np.ndarray], float]:
    """(times [s], H x W x 3 uint8 images, frames per second of sim time) of an
    animation.npz written by :func:`write_frames`."""
    with np.load(path) as data:
        times = [float(t) for t in data["times_s"]]
        shape = tuple(int(v) for v in data["shape"])
        offsets, raw = data["offsets"], data["data"].tobytes()
        fps = float(data["fps"])
    images = [np.frombuffer(zlib.decompress(raw[offsets[i]:offsets[i + 1]]), dtype=np.uint8).reshape(shape)
              for i in range(len(times))]
    return times, images, fps
