"""Terrains of the scenario files in PyBullet (flat plane, stairs, heightfield, box).

World frame ("odom"): origin on the ground under the head trunk's initial centre, x along
the initial heading, y to the left, z up; flat ground is z = 0.  The scenario's lengths
are measured in this frame (``start_x_m`` from the head trunk's centre).

* flat: a static plane.
* stairs: the plane plus one solid block per step (step k: from x = start + (k-1) run,
  k x rise high, ``width_m`` wide; the last one ``top_run`` long).  Descending: a landing
  ``steps x rise`` high from ``STAIRS_LANDING_BEHIND_M`` behind the robot to ``start_x_m``,
  then ``steps - 1`` blocks down (step k: (steps - k) x rise high); the robot starts on the
  landing (:func:`start_height`).
* box: the plane plus one block.
* heightfield: one static heightfield that is the ground everywhere the robot can go:
  flat (z = 0) behind ``start_x_m`` and in a margin around the rough patch, random
  within +-amplitude on the patch (``size_m``), blended to 0 over one ``feature_m`` at
  its border; a safety plane lies 0.2 m below the lowest point.  The surface is a
  bilinear interpolation of control points drawn uniformly in [-a, a] at ``feature_m``
  spacing from ``numpy.random.default_rng(seed)``: the same seed gives the same terrain.

:func:`height_at` gives the terrain height at (x, y) from the scenario alone (no
pybullet), for tests and metrics.  pybullet is imported only in :func:`build_terrain`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcp_gait_ros.core.scenario import BoxTerrain, FlatTerrain, HeightfieldTerrain, StairsTerrain, Terrain

__all__ = ["HeightGrid", "heightfield_grid", "height_at", "build_terrain", "start_height", "goal_x", "stairs_blocks",
           "HEIGHTFIELD_MARGIN_BEHIND_M", "HEIGHTFIELD_MARGIN_M", "STAIRS_LANDING_BEHIND_M"]

#: Flat heightfield ground behind start_x_m (the robot stands there; 10 segments are 3.3 m).
HEIGHTFIELD_MARGIN_BEHIND_M = 6.0
#: Flat heightfield ground ahead of and beside the rough patch.
HEIGHTFIELD_MARGIN_M = 2.0
#: Descending stairs: the landing the robot starts on reaches this far behind the head.
STAIRS_LANDING_BEHIND_M = 6.0


@dataclass(frozen=True)
class HeightGrid:
    """Heights z[i, j] at x = x0 + i res, y = y0 + j res (world frame)."""
    x0: float
    y0: float
    res: float
    z: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.z.shape

    def at(self, x: float, y: float) -> float:
        """Bilinear interpolation (0 outside the grid)."""
        fx, fy = (x - self.x0) / self.res, (y - self.y0) / self.res
        nx, ny = self.z.shape
        if not (0.0 <= fx <= nx - 1 and 0.0 <= fy <= ny - 1):
            return 0.0
        i, j = min(int(fx), nx - 2), min(int(fy), ny - 2)
        u, v = fx - i, fy - j
        z = self.z
        return float((1 - u) * (1 - v) * z[i, j] + u * (1 - v) * z[i + 1, j]
                     + (1 - u) * v * z[i, j + 1] + u * v * z[i + 1, j + 1])


def heightfield_grid(t: HeightfieldTerrain) -> HeightGrid:
    """The deterministic height grid of a heightfield terrain (see the module docstring)."""
    res = t.resolution_m
    lx, ly = t.size_m
    x0 = -HEIGHTFIELD_MARGIN_BEHIND_M
    x1 = t.start_x_m + lx + HEIGHTFIELD_MARGIN_M
    half_y = ly / 2.0 + HEIGHTFIELD_MARGIN_M
    nx = int(math.ceil((x1 - x0) / res)) + 1
    ny = 2 * int(math.ceil(half_y / res)) + 1
    y0 = -(ny - 1) / 2.0 * res
    xs = x0 + res * np.arange(nx)
    ys = y0 + res * np.arange(ny)
    # Random control points over the patch, spacing feature_m, values in [-a, a].
    f = t.feature_m
    cx = int(math.ceil(lx / f)) + 1
    cy = int(math.ceil(ly / f)) + 1
    rng = np.random.default_rng(t.seed)
    ctrl = rng.uniform(-t.amplitude_m, t.amplitude_m, size=(cx, cy))
    # Patch coordinates of every grid point, in control-point units.
    px = (xs - t.start_x_m) / f
    py = (ys + ly / 2.0) / f
    inside_x = (xs >= t.start_x_m) & (xs <= t.start_x_m + lx)
    inside_y = (ys >= -ly / 2.0) & (ys <= ly / 2.0)
    ix = np.clip(np.floor(px).astype(int), 0, cx - 2)
    iy = np.clip(np.floor(py).astype(int), 0, cy - 2)
    u = np.clip(px - ix, 0.0, 1.0)[:, None]
    v = np.clip(py - iy, 0.0, 1.0)[None, :]
    z = ((1 - u) * (1 - v) * ctrl[ix][:, iy] + u * (1 - v) * ctrl[ix + 1][:, iy]
         + (1 - u) * v * ctrl[ix][:, iy + 1] + u * v * ctrl[ix + 1][:, iy + 1])
    # Blend to zero over one feature length at the patch border.
    dx = np.minimum(xs - t.start_x_m, t.start_x_m + lx - xs)
    dy = np.minimum(ys + ly / 2.0, ly / 2.0 - ys)
    wx = np.clip(dx / f, 0.0, 1.0) * inside_x
    wy = np.clip(dy / f, 0.0, 1.0) * inside_y
    z = z * wx[:, None] * wy[None, :]
    return HeightGrid(x0=float(x0), y0=float(y0), res=float(res), z=z)


def stairs_blocks(t: StairsTerrain) -> list[tuple[float, float, float]]:
    """(x_start, x_end, height) of each solid step block (and of the landing, descending)."""
    if t.descending:
        out = [(-STAIRS_LANDING_BEHIND_M, t.start_x_m, t.top_height_m)]
        for k in range(1, t.steps):
            xa = t.start_x_m + (k - 1) * t.run_m
            out.append((xa, xa + t.run_m, (t.steps - k) * t.rise_m))
        return out
    out = []
    for k in range(1, t.steps + 1):
        xa = t.start_x_m + (k - 1) * t.run_m
        xb = xa + (t.top_run if k == t.steps else t.run_m)
        out.append((xa, xb, k * t.rise_m))
    return out


def start_height(terrain: Terrain) -> float:
    """Height [m] of the ground the robot starts on: a descending staircase's landing, else 0."""
    if isinstance(terrain, StairsTerrain) and terrain.descending:
        return terrain.top_height_m
    return 0.0


def goal_x(terrain: Terrain) -> float | None:
    """The line a trunk has crossed the obstacle beyond (x of the box's far face, of a
    descending staircase's last riser); None for a terrain without one (flat, rough
    ground, ascending stairs, whose goal is the top tread: ``SimulationRun.segments_on_top``)."""
    if isinstance(terrain, BoxTerrain):
        return terrain.position_m[0] + terrain.size_m[0] / 2.0
    if isinstance(terrain, StairsTerrain) and terrain.descending:
        return terrain.bottom_x_m
    return None


def height_at(terrain: Terrain, x: float, y: float, grid: HeightGrid | None = None) -> float:
    """Terrain height [m] at world (x, y) (for a heightfield: bilinear in the grid)."""
    if isinstance(terrain, FlatTerrain):
        return 0.0
    if isinstance(terrain, StairsTerrain):
        if abs(y) > terrain.width_m / 2.0:
            return 0.0
        for xa, xb, h in stairs_blocks(terrain):
            if xa <= x <= xb:
                return h
        return 0.0
    if isinstance(terrain, BoxTerrain):
        (sx, sy, sz), (px, py) = terrain.size_m, terrain.position_m
        return sz if abs(x - px) <= sx / 2.0 and abs(y - py) <= sy / 2.0 else 0.0
    if isinstance(terrain, HeightfieldTerrain):
        return (grid or heightfield_grid(terrain)).at(x, y)
    raise TypeError(f"unknown terrain {terrain!r}")


def build_terrain(client: int, terrain: Terrain, materials) -> list[int]:
    """Create the static bodies of ``terrain`` in ``client``; returns their body ids."""
    import pybullet as p  # a heavy optional import
    bodies: list[int] = []

    def static(shape: int, position, visual: int = -1) -> int:
        b = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                              baseVisualShapeIndex=visual, basePosition=list(position),
                              physicsClientId=client)
        bodies.append(b)
        return b

    def block(xa: float, xb: float, ya: float, yb: float, h: float) -> None:
        half = [(xb - xa) / 2.0, (yb - ya) / 2.0, h / 2.0]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.45, 0.42, 0.4, 1],
                                  physicsClientId=client)
        static(shape, [(xa + xb) / 2.0, (ya + yb) / 2.0, h / 2.0], vis)

    if isinstance(terrain, HeightfieldTerrain):
        grid = heightfield_grid(terrain)
        nx, ny = grid.shape
        zmin, zmax = float(grid.z.min()), float(grid.z.max())
        # PyBullet's heightfield: data[i + j * rows] with i along x, j along y; the shape is
        # centred on the grid and vertically on (min + max) / 2.
        data = grid.z.T.reshape(-1).tolist()
        shape = p.createCollisionShape(p.GEOM_HEIGHTFIELD, meshScale=[grid.res, grid.res, 1.0],
                                       heightfieldData=data, numHeightfieldRows=nx,
                                       numHeightfieldColumns=ny, physicsClientId=client)
        static(shape, [grid.x0 + (nx - 1) * grid.res / 2.0, grid.y0 + (ny - 1) * grid.res / 2.0,
                       (zmin + zmax) / 2.0])
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        static(plane, [0.0, 0.0, zmin - 0.2])
    else:
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        static(plane, [0.0, 0.0, 0.0])
        if isinstance(terrain, StairsTerrain):
            for xa, xb, h in stairs_blocks(terrain):
                block(xa, xb, -terrain.width_m / 2.0, terrain.width_m / 2.0, h)
        elif isinstance(terrain, BoxTerrain):
            (sx, sy, sz), (px, py) = terrain.size_m, terrain.position_m
            block(px - sx / 2.0, px + sx / 2.0, py - sy / 2.0, py + sy / 2.0, sz)
    for b in bodies:
        p.changeDynamics(b, -1, lateralFriction=materials.ground_friction,
                         restitution=materials.ground_restitution, physicsClientId=client)
    return bodies
