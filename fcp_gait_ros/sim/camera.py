"""Headless renders of the PyBullet world: a side camera and a tick observer.

:class:`SnapshotObserver` renders the world at chosen ticks (the state of tick k, before
the step) with PyBullet's TinyRenderer.  The run of every layout uses it for
``fcp-launch --snapshot-times`` (:class:`fcp_gait_ros.sim.run.SimulationRun`, into
RUN_DIR/snapshots.npz); :mod:`fcp_gait_ros.report.snapshots` composes the frames.
Rendering reads the world and never changes it: a run with snapshots gives the same
trajectory as one without (test/test_report.py checks it).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pybullet as p

from fcp_gait_ros.core.scenario import BoxTerrain, StairsTerrain

__all__ = ["Camera", "framed_camera", "auto_camera", "render", "snapshot_ticks", "SnapshotObserver"]


@dataclass(frozen=True)
class Camera:
    """A side camera: looks at ``target`` from ``distance`` (yaw 0 = from -y, x to the right)."""
    target: tuple = (0.0, 0.0, 0.3)
    distance: float = 16.0
    yaw_deg: float = 0.0
    pitch_deg: float = -15.0
    fov_deg: float = 10.0          # vertical
    width: int = 1200
    height: int = 300
    follow: bool = False           # target x, y track the mean trunk position

    @property
    def horizontal_fov_rad(self) -> float:
        return 2.0 * math.atan(self.width / self.height * math.tan(math.radians(self.fov_deg) / 2.0))


def framed_camera(x0: float, x1: float, z_extent: float, z_target: float, *, width: int = 1200,
                  distance: float | None = None, follow: bool = False, y: float = 0.0) -> Camera:
    """A long-lens side camera (from -y, pitched down 15 deg) whose view spans x0..x1 and
    about ``z_extent`` metres vertically at the target; the image height follows."""
    span = max(x1 - x0, 0.5)
    d = distance if distance is not None else max(16.0, 1.4 * span)
    height = int(min(max(round(width * z_extent / span), 120), width))
    vfov = math.degrees(2.0 * math.atan(z_extent / 2.0 / d))
    return Camera(target=((x0 + x1) / 2.0, y, z_target), distance=d, fov_deg=vfov,
                  width=width, height=height, follow=follow)


def auto_camera(terrain, trunk_xyz: np.ndarray, width: int = 1200) -> Camera:
    """A fixed side camera for the scenario: from the robot's tail at the start to a body
    length past a stairs' top riser or a box; on other terrain a camera that follows the
    body (same framing, target at the mean trunk position)."""
    xyz = np.asarray(trunk_xyz, dtype=float)
    x0 = float(xyz[:, 0].min()) - 0.4
    length = float(xyz[:, 0].max() - xyz[:, 0].min())
    if isinstance(terrain, StairsTerrain):
        x1 = terrain.start_x_m + (terrain.steps - 1) * terrain.run_m + length + 0.6
        top = terrain.top_height_m
        return framed_camera(x0, x1, top + 2.2, 0.3 + top / 3.0, width=width)
    if isinstance(terrain, BoxTerrain):
        x1 = terrain.position_m[0] + terrain.size_m[0] / 2.0 + length + 0.6
        return framed_camera(x0, x1, terrain.size_m[2] + 2.2, 0.3, width=width)
    cam = framed_camera(x0, x0 + length + 2.0, 2.2, float(xyz[:, 2].mean()), width=width,
                        follow=True)
    return replace(cam, target=(float(xyz[:, 0].mean()), float(xyz[:, 1].mean()), cam.target[2]))


def render(client: int, camera: Camera, trunk_xyz: np.ndarray | None = None) -> np.ndarray:
    """One H x W x 3 uint8 frame of the PyBullet world ``client`` (TinyRenderer, headless)."""
    target = list(camera.target)
    if camera.follow and trunk_xyz is not None:
        c = np.asarray(trunk_xyz, dtype=float).mean(axis=0)
        target = [float(c[0]), float(c[1]), float(camera.target[2])]
    view = p.computeViewMatrixFromYawPitchRoll(cameraTargetPosition=target,
                                               distance=camera.distance, yaw=camera.yaw_deg,
                                               pitch=camera.pitch_deg, roll=0.0, upAxisIndex=2)
    proj = p.computeProjectionMatrixFOV(fov=camera.fov_deg, aspect=camera.width / camera.height,
                                        nearVal=0.1, farVal=4.0 * camera.distance + 20.0)
    _, _, rgba, _, _ = p.getCameraImage(camera.width, camera.height, view, proj, shadow=1,
                                        lightDirection=[2.0, -3.0, 5.0],
                                        renderer=p.ER_TINY_RENDERER, physicsClientId=client)
    img = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)
    return img[:, :, :3].copy()


def snapshot_ticks(times_s: Sequence[float], control_dt_s: float, run_ticks: int) -> list[int]:
    """The tick of each time, within the ticks a run of ``run_ticks`` observes (0..run_ticks-1)."""
    last = max(run_ticks - 1, 0)
    return [min(max(int(round(t / control_dt_s)), 0), last) for t in times_s]


class SnapshotObserver:
    """Tick observer (lockstep.TickObserver) rendering ``sim`` at the given ticks.

    ``frames``: (sim time of the frame [s], image) in the order of ``ticks``.
    """

    def __init__(self, sim, ticks: Sequence[int], control_dt_s: float,
                 camera: Camera | None = None, terrain=None):
        self.sim, self.dt = sim, control_dt_s
        self.ticks = list(ticks)
        self._wanted = set(self.ticks)
        self.camera = camera
        self.terrain = terrain
        self._images: dict[int, np.ndarray] = {}

    def __call__(self, tick: int, states, commands) -> None:
        if self.camera is None:          # framed on the first tick observed (the start)
            self.camera = auto_camera(self.terrain, self.sim.trunk_poses()[:, :3])
        if tick not in self._wanted:
            return
        xyz = self.sim.trunk_poses()[:, :3]
        self._images[tick] = render(self.sim.client, self.camera, xyz)

    @property
    def frames(self) -> list[tuple[float, np.ndarray]]:
        return [(round(k * self.dt, 3), self._images[k]) for k in self.ticks if k in self._images]
