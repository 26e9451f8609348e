"""The figures of a run: pure matplotlib, arrays in, a ``Figure`` or a PNG file out.

Each figure has a builder that returns the :class:`matplotlib.figure.Figure` (what the
tests inspect: the plotted data, the axes, the labels) and a writer that saves it as PNG
and returns the path:

* :func:`contacts_plot` / :func:`contacts_figure` -- Fig. 11 analogue: the first legs'
  contact points on the ground plane (left and right in two colours) with the head path,
  coloured and labelled by the teleop command in force;
* :func:`gait_plot` / :func:`gait_figure` -- gait diagram: the mode of every leg over
  time, left legs L1..LN (head to tail) in the upper panel, right legs in the lower one,
  so the contact point travelling tail-wards shows as diagonal stripes (:func:`gait_rows`
  gives the matrix);
* :func:`paths_plot` / :func:`paths_figure` -- the trunk paths of all N segments in the
  xy plane (and their heights over time);
* :func:`heading_plot` / :func:`heading_figure` -- the head's heading and the desired
  heading psi* over time, the command phases shaded (closed-loop steering);
* :func:`snapshots_plot` / :func:`snapshots_figure` -- rendered frames
  (fcp_gait_ros.report.snapshots) composed into one image with time labels (Fig. 12
  analogue).

The figures are plain ``Figure`` objects, not pyplot's: nothing is kept in a global
registry, and saving renders with Agg.  Figures are small (dpi 90 by default);
:func:`save_png` re-encodes a PNG with a 256-colour palette when it is larger than
``max_bytes``.  No rclpy, no pybullet.
"""
from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from PIL import Image

__all__ = ["MODE_COLOURS", "MODE_LABELS", "SIDE_COLOURS", "COMMAND_COLOURS", "DEFAULT_DPI",
           "MAX_BYTES", "save_png", "gait_rows", "gait_rgb", "gait_plot", "gait_figure",
           "contacts_plot", "contacts_figure", "paths_plot", "paths_figure", "snapshots_plot",
           "snapshots_figure", "heading_plot", "heading_figure", "hex_to_rgb"]

DEFAULT_DPI = 90
#: PNGs larger than this are re-encoded with a 256-colour palette (docs/figures stay small).
MAX_BYTES = 100_000

#: mode -> colour of the gait diagram (0: unknown).
MODE_COLOURS = {0: "#ffffff", 1: "#fee08b", 2: "#fdae61", 3: "#d73027", 4: "#313695"}
MODE_LABELS = {1: "mode 1 (leaving)", 2: "mode 2 (midair P_up)", 3: "mode 3 (approaching)",
               4: "mode 4 (stance)"}
SIDE_COLOURS = {"L": "#1f77b4", "R": "#d62728"}
COMMAND_COLOURS = {"forward": "#444444", "left": "#2ca02c", "right": "#ff7f0e",
                   "stop": "#9467bd"}


def hex_to_rgb(colour: str) -> tuple[int, int, int]:
    c = colour.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def save_png(fig: Figure, out, dpi: int = DEFAULT_DPI, max_bytes: int | None = MAX_BYTES) -> Path:
    """Save ``fig`` as PNG to ``out`` (folders created), return the path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    data = buf.getvalue()
    if max_bytes is not None and len(data) > max_bytes:
        img = Image.open(io.BytesIO(data)).convert("RGB")
        small = io.BytesIO()
        img.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE) \
           .save(small, format="PNG", optimize=True)
        if len(small.getvalue()) < len(data):
            data = small.getvalue()
    out.write_bytes(data)
    return out


def _draw_regions(ax, regions) -> None:
    """Shade terrain footprints: (x0, y0, x1, y1, label) rectangles in the xy plane."""
    for k, (x0, y0, x1, y1, label) in enumerate(regions or ()):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="0.85", edgecolor="0.55",
                               lw=0.8, alpha=0.6, zorder=0, label=label if k == 0 else None))


# --------------------------------------------------------------------------- gait diagram

def gait_rows(modes: np.ndarray) -> tuple[list[str], np.ndarray]:
    """(row labels, 2N x T matrix) of ``modes`` (T x 2N, leg order L1, R1, L2, ...) in the
    order drawn: L1..LN (head to tail), then R1..RN."""
    m = np.asarray(modes)
    if m.ndim != 2 or m.shape[1] % 2:
        raise ValueError(f"modes must be T x 2N, got shape {m.shape}")
    n = m.shape[1] // 2
    order = [2 * i for i in range(n)] + [2 * i + 1 for i in range(n)]
    labels = [f"L{i + 1}" for i in range(n)] + [f"R{i + 1}" for i in range(n)]
    return labels, m[:, order].T


def gait_rgb(modes: np.ndarray) -> np.ndarray:
    """The gait diagram as an RGB uint8 image (2N x T x 3), rows as :func:`gait_rows`."""
    _, rows = gait_rows(modes)
    lut = np.zeros((256, 3), dtype=np.uint8)
    for mode, colour in MODE_COLOURS.items():
        lut[mode] = hex_to_rgb(colour)
    return lut[np.clip(rows.astype(np.int64), 0, 255)]


def gait_plot(modes: np.ndarray, control_dt_s: float, *,
              t_range: tuple[float, float] | None = None, title: str | None = None,
              width_in: float = 10.0) -> Figure:
    """Swing/stance of all 2N legs over time: two panels (left legs, right legs), legs head
    (top) to tail (bottom), one column per tick (``t_range``: the ticks of that window of
    sim time [s]), colours :data:`MODE_COLOURS`, x in sim time."""
    m = np.asarray(modes)
    labels, rows = gait_rows(m)
    n = m.shape[1] // 2
    ticks = m.shape[0]
    k0, k1 = 0, ticks
    if t_range is not None:
        k0 = max(0, int(round(t_range[0] / control_dt_s)))
        k1 = min(ticks, max(k0 + 1, int(round(t_range[1] / control_dt_s))))
    rows = rows[:, k0:k1]
    cmap = ListedColormap([MODE_COLOURS[k] for k in range(5)])
    height = 1.15 + 0.19 * 2 * n + 0.12
    fig = Figure(figsize=(width_in, height))
    axes = fig.subplots(2, 1, sharex=True, gridspec_kw={"hspace": 0.12})
    extent = (k0 * control_dt_s, k1 * control_dt_s, n - 0.5, -0.5)
    for p, (ax, side) in enumerate(zip(axes, ("left", "right"))):
        ax.imshow(np.clip(rows[p * n:(p + 1) * n], 0, 4), cmap=cmap, vmin=-0.5, vmax=4.5,
                  aspect="auto", interpolation="nearest", extent=extent)
        ax.set_yticks(range(n))
        ax.set_yticklabels(labels[p * n:(p + 1) * n], fontsize=7)
        ax.set_ylabel(f"{side} legs\nhead \u2192 tail", fontsize=8)
    axes[-1].set_xlabel("sim time [s]")
    handles = [Patch(facecolor=MODE_COLOURS[k], edgecolor="0.5", label=MODE_LABELS[k]) for k in (1, 2, 3, 4)]
    fig.suptitle(title or "Gait diagram", y=1.0 - 0.08 / height, va="top", fontsize=10)
    fig.legend(handles=handles, loc="upper center", ncol=4, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.3 / height))
    fig.subplots_adjust(left=0.08, right=0.99, top=1.0 - 0.65 / height, bottom=0.5 / height)
    return fig


def gait_figure(modes: np.ndarray, control_dt_s: float, out, *,
                t_range: tuple[float, float] | None = None, title: str | None = None,
                dpi: int = DEFAULT_DPI, width_in: float = 10.0) -> Path:
    """:func:`gait_plot` as a PNG file ``out``."""
    return save_png(gait_plot(modes, control_dt_s, t_range=t_range, title=title, width_in=width_in),
                    out, dpi)


# --------------------------------------------------------------------------- contact points

def _phase_slices(t: np.ndarray, phases: Sequence[dict]) -> list[tuple[dict, np.ndarray]]:
    out = []
    for ph in phases:
        t0 = float(ph["t0_s"])
        t1 = float(ph["t1_s"]) if ph.get("t1_s") is not None else float("inf")
        idx = np.nonzero((t >= t0 - 1e-9) & (t <= t1 + 1e-9))[0]
        if idx.size:
            out.append((ph, idx))
    return out


def contacts_plot(head_xy: np.ndarray, left: np.ndarray, right: np.ndarray, *,
                  head_t: np.ndarray | None = None, phases: Sequence[dict] = (),
                  title: str | None = None, regions: Sequence[tuple] = ()) -> Figure:
    """The first legs' contact points (``left``, ``right``: K x 2 or K x 3 world points) on
    the ground plane, with the head path (S x 2) coloured by the command in force;
    ``regions``: terrain footprints (x0, y0, x1, y1, label) drawn underneath."""
    head = np.asarray(head_xy, dtype=float).reshape(-1, 2)
    left = np.asarray(left, dtype=float).reshape(-1, np.asarray(left).shape[-1] if np.size(left) else 3)
    right = np.asarray(right, dtype=float).reshape(-1, np.asarray(right).shape[-1] if np.size(right) else 3)
    t = np.arange(len(head), dtype=float) if head_t is None else np.asarray(head_t, dtype=float)
    fig = Figure(figsize=(8.0, 6.5))
    ax = fig.subplots()
    _draw_regions(ax, regions)
    slices = _phase_slices(t, phases) if len(head) else []
    if slices:
        seen = set()
        for ph, idx in slices:
            cmd = str(ph["command"])
            lo = max(idx[0] - 1, 0)
            seg = head[lo:idx[-1] + 1]
            ax.plot(seg[:, 0], seg[:, 1], "-", lw=2.0, color=COMMAND_COLOURS.get(cmd, "0.3"),
                    label=None if cmd in seen else f"head path: {cmd}", zorder=2)
            seen.add(cmd)
            x, y = head[idx[0]]
            ax.plot([x], [y], "o", ms=5, mfc="white", mec="k", zorder=4)
            ax.annotate(f"{float(ph['t0_s']):g} s: {cmd}", (x, y), xytext=(6, 6),
                        textcoords="offset points", fontsize=8,
                        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.85},
                        zorder=5)
    elif len(head):
        ax.plot(head[:, 0], head[:, 1], "-", lw=2.0, color="0.3", label="head path", zorder=2)
    if len(head):
        ax.plot(head[:1, 0], head[:1, 1], "k^", ms=8, label="head start", zorder=4)
    for side, pts in (("L", left), ("R", right)):
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], "o", ms=3.5, color=SIDE_COLOURS[side], zorder=3,
                    label=f"contact points of {'left' if side == 'L' else 'right'} first leg "
                          f"({len(pts)})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_xlabel("x (odom) [m]")
    ax.set_ylabel("y (odom) [m]")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best", framealpha=0.85)
    else:
        ax.text(0.5, 0.5, "no head path and no contact points", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    ax.set_title(title or "Contact points of the first legs", fontsize=10)
    fig.tight_layout()
    return fig


def contacts_figure(head_xy: np.ndarray, left: np.ndarray, right: np.ndarray, out, *,
                    head_t: np.ndarray | None = None, phases: Sequence[dict] = (),
                    title: str | None = None, regions: Sequence[tuple] = (),
                    dpi: int = DEFAULT_DPI) -> Path:
    """:func:`contacts_plot` as a PNG file ``out``."""
    return save_png(contacts_plot(head_xy, left, right, head_t=head_t, phases=phases, title=title,
                                  regions=regions), out, dpi)


# --------------------------------------------------------------------------- trunk paths

def _phase_colour(command: str) -> str:
    return COMMAND_COLOURS.get(command, "#17becf" if command.startswith("twist:") else "#999999")


def heading_plot(t: np.ndarray, heading_rad: np.ndarray, reference_rad: np.ndarray, *,
                 phases: Sequence[dict] = (), title: str | None = None) -> Figure:
    """Heading and psi* [deg] over time (upper panel), their difference (lower panel),
    each command phase shaded in its command's colour and labelled."""
    t = np.asarray(t, dtype=float)
    h, r = np.degrees(np.asarray(heading_rad, dtype=float)), np.degrees(np.asarray(reference_rad, dtype=float))
    fig = Figure(figsize=(9.0, 5.0))
    ax, ax_e = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    for ph in phases:
        t0 = float(ph["t0_s"])
        t1 = float(ph["t1_s"]) if ph.get("t1_s") is not None else (float(t[-1]) if len(t) else t0)
        colour = _phase_colour(str(ph["command"]))
        for a in (ax, ax_e):
            a.axvspan(t0, t1, color=colour, alpha=0.12, lw=0)
        ax.text(t0, 1.0, f" {ph['command']}", transform=ax.get_xaxis_transform(), va="bottom", ha="left",
                fontsize=7, color=colour, clip_on=False)
    ax.plot(t, r, color="#111111", lw=1.2, ls="--", label="desired heading ψ*")
    ax.plot(t, h, color="#1f77b4", lw=1.0, label="head's heading")
    ax.set_ylabel("heading [deg]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    ax_e.plot(t, h - r, color="#d62728", lw=0.9)
    ax_e.axhline(0.0, color="#111111", lw=0.6)
    ax_e.set_ylabel("heading − ψ* [deg]")
    ax_e.set_xlabel("time [s]")
    ax_e.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def heading_figure(t: np.ndarray, heading_rad: np.ndarray, reference_rad: np.ndarray, out, *,
                   phases: Sequence[dict] = (), title: str | None = None, dpi: int = DEFAULT_DPI) -> Path:
    return save_png(heading_plot(t, heading_rad, reference_rad, phases=phases, title=title), out, dpi=dpi)


def paths_plot(trunk_xyz: np.ndarray, t: np.ndarray, *, title: str | None = None,
               regions: Sequence[tuple] = ()) -> Figure:
    """Trunk paths of all N segments in the xy plane (segment 1 = head, darkest), the body
    at the start (grey) and at the end (black), and the trunk heights over time;
    ``regions``: terrain footprints (x0, y0, x1, y1, label) drawn underneath."""
    xyz = np.asarray(trunk_xyz, dtype=float)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise ValueError(f"trunk_xyz must be S x N x 3, got shape {xyz.shape}")
    t = np.asarray(t, dtype=float)
    n = xyz.shape[1]
    fig = Figure(figsize=(7.5, 7.5))
    ax, az = fig.subplots(2, 1, gridspec_kw={"height_ratios": [3, 1.1]})
    _draw_regions(ax, regions)
    colours = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, max(n, 2)))
    for i in range(n):
        label = "segment 1 (head)" if i == 0 else (f"segment {n} (tail)" if i == n - 1 else None)
        ax.plot(xyz[:, i, 0], xyz[:, i, 1], "-", lw=1.0 if i else 1.8, color=colours[i],
                label=label, zorder=3 if i == 0 else 2)
        az.plot(t, xyz[:, i, 2], "-", lw=0.8 if i else 1.4, color=colours[i])
    if len(xyz):
        ax.plot(xyz[0, :, 0], xyz[0, :, 1], "o-", color="0.6", ms=3, lw=1, label="body at start", zorder=4)
        ax.plot(xyz[-1, :, 0], xyz[-1, :, 1], "s-", color="k", ms=3, lw=1,
                label=f"body at {t[-1]:.1f} s", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_xlabel("x (odom) [m]")
    ax.set_ylabel("y (odom) [m]")
    ax.legend(fontsize=8, loc="best", framealpha=0.85)
    ax.set_title(title or f"Trunk paths of the {n} segments", fontsize=10)
    az.grid(True, lw=0.4, alpha=0.6)
    az.set_xlabel("sim time [s]")
    az.set_ylabel("trunk height z [m]")
    fig.tight_layout()
    return fig


def paths_figure(trunk_xyz: np.ndarray, t: np.ndarray, out, *, title: str | None = None,
                 regions: Sequence[tuple] = (), dpi: int = DEFAULT_DPI) -> Path:
    """:func:`paths_plot` as a PNG file ``out``."""
    return save_png(paths_plot(trunk_xyz, t, title=title, regions=regions), out, dpi)


# --------------------------------------------------------------------------- snapshots

def snapshots_plot(frames: Sequence[tuple[float, np.ndarray]], *, ncols: int | None = None,
                   title: str | None = None, frame_width_px: int | None = None,
                   dpi: int = DEFAULT_DPI) -> Figure:
    """Compose rendered frames ((sim time, H x W x 3 uint8) pairs) into one image, in rows
    of ``ncols`` (default: 1 for panoramic frames wider than 2:1, else 2), each labelled
    with its time; a frame is ``frame_width_px`` wide when saved at ``dpi``."""
    if not frames:
        raise ValueError("no frames to compose")
    h, w = np.asarray(frames[0][1]).shape[:2]
    if ncols is None:
        ncols = 1 if w > 2 * h else 2
    ncols = max(1, min(ncols, len(frames)))
    nrows = (len(frames) + ncols - 1) // ncols
    if frame_width_px is None:
        frame_width_px = 800 if ncols == 1 else 400
    fw = frame_width_px / dpi
    fh = fw * h / w
    top = 0.35 if title else 0.05
    fig = Figure(figsize=(ncols * fw, nrows * (fh + 0.05) + top))
    for k, (time_s, img) in enumerate(frames):
        r, c = divmod(k, ncols)
        left = c / ncols
        bottom = 1.0 - (top + (r + 1) * (fh + 0.05)) / fig.get_figheight()
        ax = fig.add_axes((left + 0.002, bottom, 1.0 / ncols - 0.004, fh / fig.get_figheight()))
        ax.imshow(np.asarray(img)[..., :3], interpolation="antialiased")
        ax.set_axis_off()
        ax.text(0.01, 0.95, f"t = {round(float(time_s), 1):g} s", transform=ax.transAxes, fontsize=9, va="top",
                bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.6", "alpha": 0.9})
    if title:
        fig.suptitle(title, fontsize=10, y=1.0 - 0.08 / fig.get_figheight())
    return fig


def snapshots_figure(frames: Sequence[tuple[float, np.ndarray]], out, *,
                     ncols: int | None = None, title: str | None = None,
                     frame_width_px: int | None = None, dpi: int = DEFAULT_DPI) -> Path:
    """:func:`snapshots_plot` as a PNG file ``out``."""
    return save_png(snapshots_plot(frames, ncols=ncols, title=title, frame_width_px=frame_width_px,
                                   dpi=dpi), out, dpi)
