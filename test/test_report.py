"""fcp_gait_ros.report: figures, run folders and bags as input, the CLI, the results page.

* each figure, read back from its matplotlib Figure before it is saved, shows the data it
  was given: the gait diagram's two panels hold the left and the right legs' mode rows
  (head to tail) in the modes' colours, the contact figure the first legs' points and the
  head path per command, the paths figure every trunk's path and height, the snapshot
  strip each frame with its time; axes, labels, legends and terrain footprints too;
* the saved gait PNG shows each swing mode at its ticks, and a large PNG falls back to a
  palette;
* ``fcp-report RUN_DIR`` writes contacts/gait/paths.png and prints their paths;
* a bag written with BagWriter from synthetic LegCommand/LegState/PoseArray messages gives
  the same modes, trunk paths and first-leg contact points as the equivalent history;
* missing / unknown / incomplete inputs: one-line error, exit code 1, no traceback;
* snapshots render headless, and rendering does not change the trajectory;
* the results page: scenario copies (rough seeds, shortened duration), floors, the page.
No long simulations: the few PyBullet runs are a fraction of a second of sim time.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fcp_gait_ros.report import figures as F
from fcp_gait_ros.report.cli import default_families
from fcp_gait_ros.report.cli import main as report_main
from fcp_gait_ros.report.data import landings_from_modes, load_bag, load_input, load_run_dir
from fcp_gait_ros.report.errors import ReportError

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
N, T, DT, W = 3, 60, 0.01, 0.15


def _is_png(path: Path, min_bytes: int = 2000) -> bool:
    data = Path(path).read_bytes()
    return data[:8] == PNG and len(data) >= min_bytes


# --------------------------------------------------------------------------- a synthetic run

def _modes() -> np.ndarray:
    """T x 2N: leg j swings (1, 2, 3 for 3 ticks each) from tick 5 + 8 j, else stance."""
    m = np.full((T, 2 * N), 4, dtype=np.int8)
    for j in range(2 * N):
        k = 5 + 8 * j
        m[k:k + 3, j], m[k + 3:k + 6, j], m[k + 6:k + 9, j] = 1, 2, 3
    return m


def _quat_yaw(yaw: float) -> tuple:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _trunks(k: int) -> tuple[np.ndarray, list]:
    """Trunk centres (N x 3) and quaternions at tick k: moving forward while turning left."""
    yaw = 0.01 * k
    pos = np.array([[0.02 * k - 0.45 * i, 0.001 * k * i, 0.22 + 0.001 * i] for i in range(N)])
    return pos, [_quat_yaw(yaw - 0.02 * i) for i in range(N)]


def _tip_leg(k: int, side: str) -> np.ndarray:
    return np.array([0.01 * k, 0.375 + 0.001 * k, 0.2 - 0.0005 * k]) * (1 if side == "L" else 1.1)


def _tip_world(k: int, side: str) -> np.ndarray:
    """Independent of report.data: leg frame axes in the trunk: left diag(-1, 1, -1),
    right diag(1, -1, -1); origin (0, +-W, 0); trunk yaw about z."""
    pos, quats = _trunks(k)
    yaw = 2 * math.atan2(quats[0][2], quats[0][3])
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    axes = np.diag([-1.0, 1.0, -1.0]) if side == "L" else np.diag([1.0, -1.0, -1.0])
    origin = np.array([0.0, W if side == "L" else -W, 0.0])
    return pos[0] + rz @ (origin + axes @ _tip_leg(k, side))


def _phases():
    return [{"command": "forward", "t0_s": 0.0, "t1_s": 0.2, "forward_m": 0.1, "heading_change_deg": 1.0},
            {"command": "left", "t0_s": 0.2, "t1_s": None, "forward_m": 0.2, "heading_change_deg": 20.0}]


def _write_run_dir(d: Path) -> Path:
    modes = _modes()
    landings = []
    for j in range(2 * N):
        for k in landings_from_modes(modes[:, j]):
            seg, side = j // 2 + 1, "LR"[j % 2]
            point = _tip_world(int(k), side) if seg == 1 else [0.1 * j, 0.0, 0.02]
            landings.append({"tick": int(k), "segment": seg, "side": side,
                             "point": [float(v) for v in point]})
    trunk = np.array([_trunks(k)[0] for k in range(T)], dtype=np.float32)
    d.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(d / "history.npz", control_dt_s=DT, modes=modes, trunk_xyz=trunk,
                        landings=json.dumps(landings), phases=json.dumps(_phases()))
    (d / "summary.json").write_text(json.dumps({"scenario": "turn", "sim_time_s": T * DT,
                                                "phases": _phases()}))
    return d


def _write_bag(path: Path, pose_every: int = 5, drop_state_tick: int | None = None) -> Path:
    from geometry_msgs.msg import Pose, PoseArray
    from std_msgs.msg import String

    from fcp_gait_msgs.msg import LegCommand, LegState
    from fcp_gait_ros.bag.writer import BagWriter
    modes = _modes()
    dt_ns = int(round(DT * 1e9))

    def stamp(h, k):
        h.stamp.sec, h.stamp.nanosec = divmod(k * dt_ns, 10**9)

    with BagWriter(path, metadata={"scenario": "turn", "clock": "sim"}) as bag:
        for k in range(T):
            t = k * dt_ns
            if k in (0, 20):
                s = String()
                s.data = "forward" if k == 0 else "left"
                bag.write_message("/fcp/teleop", s, t)
            pos, quats = _trunks(k)
            for j in range(2 * N):
                seg, side = j // 2 + 1, "LR"[j % 2]
                c = LegCommand()
                stamp(c.header, k)
                c.header.frame_id = f"leg_{side}{seg}"
                c.tick, c.segment, c.side, c.mode = k, seg, j % 2, int(modes[k, j])
                bag.write_message(f"/fcp/leg_{side}{seg}/command", c, t)
                if seg == 1 and k != drop_state_tick:
                    s = LegState()
                    stamp(s.header, k)
                    s.header.frame_id = f"leg_{side}1"
                    s.tick, s.segment, s.side = k, 1, j % 2
                    s.tip_position = _tip_leg(k, side)
                    p, q = s.trunk_pose.position, s.trunk_pose.orientation
                    p.x, p.y, p.z = (float(v) for v in pos[0])
                    q.x, q.y, q.z, q.w = quats[0]
                    bag.write_message(f"/fcp/leg_{side}1/state", s, t)
            if k % pose_every == 0:
                pa = PoseArray()
                stamp(pa.header, k)
                pa.header.frame_id = "odom"
                for i in range(N):
                    ps = Pose()
                    ps.position.x, ps.position.y, ps.position.z = (float(v) for v in pos[i])
                    (ps.orientation.x, ps.orientation.y, ps.orientation.z,
                     ps.orientation.w) = quats[i]
                    pa.poses.append(ps)
                bag.write_message("/fcp/trunk_poses", pa, t)
    return path


# --------------------------------------------------------------------------- figures
# The builders (*_plot) return the matplotlib Figure: the tests read back what it shows
# (plotted data, axes, labels, legend).  The writers (*_figure) save that figure as PNG.

def _legend_texts(fig_or_ax) -> list[str]:
    legends = fig_or_ax.legends if hasattr(fig_or_ax, "legends") else [fig_or_ax.get_legend()]
    return [t.get_text() for lg in legends if lg is not None for t in lg.get_texts()]


def _lines_by_label(ax) -> dict:
    return {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}


def test_gait_rows_order_and_rgb():
    modes = _modes()
    labels, rows = F.gait_rows(modes)
    assert labels == ["L1", "L2", "L3", "R1", "R2", "R3"]
    assert rows.shape == (2 * N, T)
    assert np.array_equal(rows[0], modes[:, 0]) and np.array_equal(rows[N], modes[:, 1])
    rgb = F.gait_rgb(modes)
    assert rgb.shape == (2 * N, T, 3)
    assert tuple(rgb[1, 5 + 8 * 2]) == F.hex_to_rgb(F.MODE_COLOURS[1])      # L2 = leg 2
    assert tuple(rgb[1, 0]) == F.hex_to_rgb(F.MODE_COLOURS[4])
    with pytest.raises(ValueError, match="T x 2N"):
        F.gait_rows(np.zeros((4, 3)))


def test_gait_plot_shows_each_legs_modes_in_its_row():
    """Upper panel: the left legs' mode matrix, head (top) to tail; lower panel: the
    right legs'; x in sim time; each mode drawn in its colour; the legend names the modes."""
    from matplotlib.colors import to_rgba
    modes = _modes()
    fig = F.gait_plot(modes, DT, title="synthetic")
    upper, lower = fig.axes
    for p, (ax, side) in enumerate(((upper, "L"), (lower, "R"))):
        (image,) = ax.images
        shown = np.asarray(image.get_array())
        assert np.array_equal(shown, modes[:, p::2].T)          # row r = leg (r + 1, side)
        assert [t.get_text() for t in ax.get_yticklabels()] == [f"{side}{i}" for i in range(1, N + 1)]
        assert image.get_extent() == [0.0, T * DT, N - 0.5, -0.5]   # row 0 (head) at the top
        rgba = image.to_rgba(shown)
        for mode, colour in F.MODE_COLOURS.items():
            if (shown == mode).any():
                assert np.allclose(rgba[shown == mode], to_rgba(colour)), (side, mode)
    assert "left legs" in upper.get_ylabel() and "right legs" in lower.get_ylabel()
    assert lower.get_xlabel() == "sim time [s]"
    assert _legend_texts(fig) == [F.MODE_LABELS[k] for k in (1, 2, 3, 4)]
    assert fig.get_suptitle() == "synthetic"


def test_gait_plot_window_shows_only_its_ticks():
    modes = _modes()
    fig = F.gait_plot(modes, DT, t_range=(0.1, 0.3))
    image = fig.axes[0].images[0]
    assert np.array_equal(np.asarray(image.get_array()), modes[10:30, 0::2].T)
    assert image.get_extent()[:2] == [pytest.approx(0.1), pytest.approx(0.3)]


def test_gait_figure_png_shows_the_diagonal(tmp_path):
    """The saved PNG: two panels of N rows; in row r of a panel each swing mode appears in
    the columns of its ticks (a diagonal: each leg later than the one in front)."""
    from PIL import Image
    modes = _modes()
    out = F.gait_figure(modes, DT, tmp_path / "gait.png", dpi=80)
    assert _is_png(out)
    img = np.asarray(Image.open(out).convert("RGB"))
    stance = _colour_mask(img, F.MODE_COLOURS[4])
    rows_with = np.nonzero(stance.sum(axis=1) > 50)[0]
    panels = np.split(rows_with, np.nonzero(np.diff(rows_with) > 1)[0] + 1)
    assert len(panels) == 2
    cols = np.nonzero(stance[rows_with].any(axis=0))[0]
    x0, x1 = cols.min(), cols.max() + 1
    for p, panel in enumerate(panels):
        y0, y1 = panel.min(), panel.max() + 1
        assert y1 - y0 > 3 * N
        for r in range(N):
            j = 2 * r + p                                  # leg index (L: even, R: odd)
            yc = int(y0 + (r + 0.5) * (y1 - y0) / N)
            line = img[yc:yc + 1, x0:x1]
            for mode in (1, 2, 3):
                xs = np.nonzero(_colour_mask(line, F.MODE_COLOURS[mode])[0])[0]
                assert xs.size, f"panel {p} row {r}: no mode {mode}"
                ticks = (np.nonzero(modes[:, j] == mode)[0] + 0.5) / T * (x1 - x0)
                assert abs(xs.mean() - ticks.mean()) < 2.0, (p, r, mode)
            assert _colour_mask(line, F.MODE_COLOURS[4])[0].mean() > 0.5


def _colour_mask(img: np.ndarray, colour: str, tol: int = 6) -> np.ndarray:
    return np.all(np.abs(img[..., :3].astype(int) - np.array(F.hex_to_rgb(colour))) <= tol, axis=-1)


def test_contacts_plot_shows_the_points_and_the_head_path_per_command():
    head = np.array([_trunks(k)[0][0, :2] for k in range(T)])
    t = np.arange(T) * DT
    left = np.array([[0.1, 0.4, 0.0], [0.3, 0.45, 0.0]])
    right = np.array([[0.2, -0.3, 0.0]])
    box = (0.5, -1.0, 1.0, 1.0, "box")
    fig = F.contacts_plot(head, left, right, head_t=t, phases=_phases(), title="synthetic",
                          regions=[box])
    (ax,) = fig.axes
    lines = _lines_by_label(ax)
    assert np.array_equal(lines["contact points of left first leg (2)"].get_xydata(), left[:, :2])
    assert np.array_equal(lines["contact points of right first leg (1)"].get_xydata(), right[:, :2])
    assert lines["contact points of left first leg (2)"].get_color() == F.SIDE_COLOURS["L"]
    assert lines["contact points of right first leg (1)"].get_color() == F.SIDE_COLOURS["R"]
    # the head path in one piece per phase, each starting where the one before ended
    forward, left_turn = lines["head path: forward"], lines["head path: left"]
    assert np.array_equal(forward.get_xydata(), head[:21])             # t 0 .. 0.2 s
    assert np.array_equal(left_turn.get_xydata(), head[19:])           # from tick 20, joined
    assert forward.get_color() == F.COMMAND_COLOURS["forward"]
    assert left_turn.get_color() == F.COMMAND_COLOURS["left"]
    assert np.array_equal(lines["head start"].get_xydata(), head[:1])
    assert sorted(a.get_text() for a in ax.texts) == ["0 s: forward", "0.2 s: left"]
    (patch,) = ax.patches
    assert (patch.get_x(), patch.get_y(), patch.get_width(), patch.get_height()) == (0.5, -1.0, 0.5, 2.0)
    assert "box" in _legend_texts(ax)
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ("x (odom) [m]", "y (odom) [m]", "synthetic")


def test_contacts_plot_without_phases_and_empty():
    head = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.05]])
    (ax,) = F.contacts_plot(head, [], []).axes
    assert np.array_equal(_lines_by_label(ax)["head path"].get_xydata(), head)
    assert "contact points" not in " ".join(_lines_by_label(ax))
    (ax,) = F.contacts_plot(np.zeros((0, 2)), [], []).axes
    assert len(ax.lines) == 0 and ax.get_legend() is None
    assert [t.get_text() for t in ax.texts] == ["no head path and no contact points"]


def test_paths_plot_shows_every_trunk_path_and_height():
    trunk = np.array([_trunks(k)[0] for k in range(T)])
    t = np.arange(T) * DT
    fig = F.paths_plot(trunk, t, regions=[(1.5, -1.0, 2.5, 1.0, "step 1")])
    ax, az = fig.axes
    for i in range(N):
        assert np.array_equal(ax.lines[i].get_xydata(), trunk[:, i, :2]), i
        assert np.array_equal(az.lines[i].get_xydata(), np.column_stack([t, trunk[:, i, 2]])), i
    lines = _lines_by_label(ax)
    assert np.array_equal(lines["body at start"].get_xydata(), trunk[0, :, :2])
    assert np.array_equal(lines["body at 0.6 s"].get_xydata(), trunk[-1, :, :2])
    assert sorted(_legend_texts(ax)) == ["body at 0.6 s", "body at start", "segment 1 (head)",
                                         f"segment {N} (tail)", "step 1"]
    assert ax.get_title() == f"Trunk paths of the {N} segments"
    assert (az.get_xlabel(), az.get_ylabel()) == ("sim time [s]", "trunk height z [m]")
    with pytest.raises(ValueError, match="S x N x 3"):
        F.paths_plot(trunk[:, :, :2], t)


def test_snapshots_plot_shows_each_frame_with_its_time():
    rng = np.random.default_rng(0)
    frames = [(t, rng.integers(0, 255, (60, 160, 3), dtype=np.uint8)) for t in (0.0, 1.0, 2.5)]
    fig = F.snapshots_plot(frames, title="noise")
    assert len(fig.axes) == 3
    for ax, (time_s, img) in zip(fig.axes, frames):
        assert np.array_equal(np.asarray(ax.images[0].get_array()), img)
        assert [t.get_text() for t in ax.texts] == [f"t = {time_s:g} s"]
    # panoramic frames (wider than 2:1) go in one column, top to bottom
    boxes = [ax.get_position() for ax in fig.axes]
    assert len({round(b.x0, 6) for b in boxes}) == 1 and boxes[0].y0 > boxes[1].y0 > boxes[2].y0
    assert fig.get_suptitle() == "noise"
    square = [(t, np.zeros((50, 50, 3), dtype=np.uint8)) for t in (0.0, 1.0, 2.0)]
    boxes = [ax.get_position() for ax in F.snapshots_plot(square).axes]
    assert boxes[0].y0 == boxes[1].y0 > boxes[2].y0 and boxes[0].x0 < boxes[1].x0    # two columns
    with pytest.raises(ValueError):
        F.snapshots_plot([])


def test_large_png_falls_back_to_a_palette(tmp_path):
    from PIL import Image
    rng = np.random.default_rng(0)
    frames = [(t, rng.integers(0, 255, (60, 160, 3), dtype=np.uint8)) for t in (0.0, 1.0, 2.5)]
    raw = F.save_png(F.snapshots_plot(frames), tmp_path / "raw.png", max_bytes=None)
    assert raw.stat().st_size > F.MAX_BYTES                 # noise does not compress
    out = F.snapshots_figure(frames, tmp_path / "s.png")
    assert out.read_bytes()[:8] == PNG and out.stat().st_size < raw.stat().st_size
    with Image.open(out) as small, Image.open(raw) as full:
        assert small.mode == "P" and small.size == full.size


def test_heading_plot_shows_heading_reference_error_and_phases():
    t = np.arange(300) * DT
    ref = np.where(t < 1.0, 0.0, 0.1 * (t - 1.0))
    heading = ref - 0.05
    phases = [{"command": "forward", "t0_s": 0.0, "t1_s": 1.0}, {"command": "twist:0.2,0.1", "t0_s": 1.0, "t1_s": 3.0}]
    fig = F.heading_plot(t, heading, ref, phases=phases, title="x")
    ax, ax_e = fig.axes[:2]
    lines = _lines_by_label(ax)
    np.testing.assert_allclose(lines["desired heading \u03c8*"].get_ydata(), np.degrees(ref))
    np.testing.assert_allclose(lines["head's heading"].get_ydata(), np.degrees(heading))
    np.testing.assert_allclose(ax_e.lines[0].get_ydata(), np.degrees(heading - ref))
    assert [tx.get_text().strip() for tx in ax.texts] == ["forward", "twist:0.2,0.1"]
    assert len(ax.patches) == 2                        # the shaded phases


def test_cli_draws_the_heading_figure_from_a_history_with_psi_star(tmp_path, capsys):
    run = _write_run_dir(tmp_path / "run")
    with np.load(run / "history.npz") as z:
        data = dict(z)
    ticks = data["modes"].shape[0]
    np.savez(run / "history.npz", **data, heading_rad=np.linspace(0, 0.2, ticks),
             heading_ref_rad=np.linspace(0, 0.25, ticks))
    assert report_main([str(run), "--out", str(tmp_path / "figs")]) == 0
    names = [Path(p).name for p in capsys.readouterr().out.split()]
    assert "heading.png" in names and _is_png(tmp_path / "figs" / "heading.png")


# --------------------------------------------------------------------------- inputs

def test_run_dir_loads(tmp_path):
    d = load_run_dir(_write_run_dir(tmp_path / "run"))
    assert d.segments == N and d.ticks == T and d.scenario == "turn"
    c = d.contact_points()
    assert len(c["L"]) == 1 and len(c["R"]) == 1
    phases = d.phase_list()
    assert phases[-1]["t1_s"] == pytest.approx(T * DT)


def test_bag_gives_the_same_as_the_history(tmp_path):
    hist = load_run_dir(_write_run_dir(tmp_path / "run"))
    bag = load_bag(_write_bag(tmp_path / "run.mcap"))
    assert np.array_equal(bag.modes, hist.modes)
    assert bag.control_dt_s == pytest.approx(DT)
    cb, ch = bag.contact_points(), hist.contact_points()
    for side in "LR":
        assert np.array_equal(cb[side + "_ticks"], ch[side + "_ticks"])
        assert len(cb[side]) == 1
        np.testing.assert_allclose(cb[side], ch[side], atol=1e-12)
    assert np.array_equal(bag.trunk_ticks, np.arange(0, T, 5))
    np.testing.assert_allclose(bag.trunk_xyz, hist.trunk_xyz[bag.trunk_ticks], atol=1e-6)
    assert [p["command"] for p in bag.phase_list()] == ["forward", "left"]
    assert bag.phase_list()[1]["t0_s"] == pytest.approx(0.2)
    assert bag.scenario == "turn"


def test_bag_missing_state_warns(tmp_path):
    k = int(landings_from_modes(_modes()[:, 0])[0])
    warnings = []
    bag = load_bag(_write_bag(tmp_path / "b.mcap", drop_state_tick=k), warn=warnings.append)
    assert len(bag.contact_points()["L"]) == 0 and len(bag.contact_points()["R"]) == 1
    assert any("landing states missing" in w for w in warnings)


def test_load_input_errors(tmp_path):
    with pytest.raises(ReportError, match="no such file"):
        load_input(tmp_path / "nope")
    with pytest.raises(ReportError, match="no history.npz"):
        load_input(tmp_path)
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(ReportError, match="unknown input"):
        load_input(tmp_path / "x.txt")
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(ReportError):
        load_input(tmp_path / "bad.mcap")
    np.savez(tmp_path / "h.npz", modes=np.zeros((3, 4)))
    with pytest.raises(ReportError, match="missing"):
        load_input(tmp_path / "h.npz")


def test_bag_without_commands_is_an_error(tmp_path):
    from std_msgs.msg import String

    from fcp_gait_ros.bag.writer import BagWriter
    with BagWriter(tmp_path / "other.mcap") as bag:
        bag.write_message("/chatter", String(data="hi"), 1)
    with pytest.raises(ReportError, match="not a bag of the FCP graph"):
        load_bag(tmp_path / "other.mcap")


# --------------------------------------------------------------------------- CLI

def test_cli_run_dir(tmp_path, capsys):
    run = _write_run_dir(tmp_path / "run")
    assert report_main([str(run), "--out", str(tmp_path / "figs")]) == 0
    printed = capsys.readouterr().out.split()
    names = [Path(p).name for p in printed]
    assert names == ["contacts.png", "gait.png", "paths.png"]
    assert all(_is_png(Path(p)) for p in printed)
    assert report_main([str(run)]) == 0                      # default: into the run folder
    assert (run / "gait.png").is_file()


def test_cli_bag(tmp_path, capsys):
    bag = _write_bag(tmp_path / "run.mcap")
    assert report_main([str(bag), "--out", str(tmp_path / "f")]) == 0
    printed = capsys.readouterr().out.split()
    assert [Path(p).name for p in printed] == ["contacts.png", "gait.png", "paths.png"]


@pytest.mark.parametrize("args, message", [
    (["{tmp}/missing"], "no such file or directory"),
    (["{tmp}/junk.mcap"], "error:"),
])
def test_cli_bad_input_one_line(tmp_path, args, message):
    """In a process of its own: exit code 1, one line on stderr, no traceback."""
    (tmp_path / "junk.bin").write_bytes(b"\x00" * 10)
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 10)
    argv = [a.format(tmp=tmp_path) for a in args]
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.report", *argv],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fcp-report: error:") and message in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""


@pytest.mark.parametrize("name, message", [("", "not a run folder"), ("junk.bin", "unknown input"),
                                           ("x.npz", "not a run history")])
def test_cli_bad_input_in_process(tmp_path, capsys, name, message):
    (tmp_path / "junk.bin").write_bytes(b"\x00" * 10)
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    assert report_main([str(tmp_path / name)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fcp-report: error:") and message in lines[0]
    assert captured.out == ""


def test_cli_usage_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        report_main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        report_main(["x", "--gait-window", "5:1"])
    assert exc.value.code == 2


# --------------------------------------------------------------------------- snapshots (PyBullet)

def test_snapshots_render_and_do_not_change_the_trajectory(tmp_path):
    from fcp_gait_ros.report.run_figures import quiet_pybullet_import
    quiet_pybullet_import()
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.report.snapshots import render_snapshots
    from fcp_gait_ros.sim.camera import framed_camera
    from fcp_gait_ros.sim.run import run_scenario
    cfg = load_config()
    scen = load_scenario("stairs")
    ticks = 20
    reference = run_scenario(cfg, scen, ticks=ticks, keep_history=False).summary
    res = render_snapshots(cfg, scen, [0.0, ticks * cfg.sim.control_dt_s],
                           recorded_summary=reference)
    assert res.matches_recorded is True
    assert [t for t, _ in res.frames] == [0.0, pytest.approx((ticks - 1) * cfg.sim.control_dt_s)]
    img = res.frames[0][1]
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 10                                    # not a blank frame
    fig = F.snapshots_plot(res.frames)
    assert [np.array_equal(np.asarray(ax.images[0].get_array()), frame)
            for ax, (_, frame) in zip(fig.axes, res.frames)] == [True, True]
    cam = framed_camera(-3.5, 7.5, 2.8, 0.5)
    assert cam.width == 1200 and 200 < cam.height < 400


def test_run_with_snapshot_times_gives_snapshots_png_without_a_re_run(tmp_path, capsys):
    """fcp-launch --snapshot-times: the simulator renders during the run into
    snapshots.npz, and fcp-report RUN_DIR composes snapshots.png from it (no re-run);
    a corrupt snapshots.npz is a warning, not a traceback."""
    from fcp_gait_ros.report.run_figures import make_figures, quiet_pybullet_import
    quiet_pybullet_import()
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.launch.direct import run_direct
    cfg = load_config()
    run_dir = tmp_path / "run"
    run_direct(cfg, load_scenario("stairs"), 20, run_dir=run_dir, progress=False, snapshot_times=[0.0, 0.1])
    with np.load(run_dir / "snapshots.npz") as snaps:
        assert list(snaps["times_s"]) == [0.0, 0.1] and snaps["images"].std() > 10
    written = make_figures(run_dir, warn=lambda text: pytest.fail(text))
    assert run_dir / "snapshots.png" in written and _is_png(run_dir / "snapshots.png")
    assert "re-running" not in capsys.readouterr().err
    (run_dir / "snapshots.npz").write_bytes(b"not an npz")
    (run_dir / "snapshots.png").unlink()
    warnings = []
    written = make_figures(run_dir, warn=warnings.append)
    assert not (run_dir / "snapshots.png").exists()
    assert len(warnings) == 1 and "unreadable snapshots" in warnings[0]


# --------------------------------------------------------------------------- results page

def test_scenario_copy_seed_and_duration(tmp_path):
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.report.results import plan_jobs
    jobs = plan_jobs(tmp_path, ["turn", "rough", "stairs"], [7, 8], duration_s=12.0)
    assert [j.key for j in jobs] == ["turn", "rough-seed7", "rough-seed8", "stairs"]
    rough = load_scenario(jobs[1].scenario_file)
    assert rough.terrain.seed == 7 and rough.duration_s == 12.0 and rough.name == "rough"
    turn = load_scenario(jobs[0].scenario_file)
    assert [c.command for c in turn.commands] == ["forward", "left"]     # 30 s, 40 s dropped
    assert jobs[3].snapshot_times[0] == 0.0 and jobs[3].snapshot_times[-1] == 12.0
    full = plan_jobs(tmp_path / "full", ["stairs"], [], snapshots=False)
    assert full[0].duration_s == 120.0 and full[0].snapshot_times == []
    # the snapshots of a full run show the climb: the first 40 s, not the walk on the top
    full = plan_jobs(tmp_path / "full2", ["stairs"], [])
    assert full[0].snapshot_times == [0.0, 8.0, 16.0, 24.0, 32.0, 40.0]


def test_results_processes_run_is_a_launched_campaign_run_with_the_illustration_seed(tmp_path, monkeypatch):
    """An illustration run in the processes layout goes through the campaign's launcher
    (its own ROS domain, a timeout) into the job's run folder, as the same perturbed run
    as in direct; a failed launch is one line naming the run and the launcher's last line."""
    from fcp_gait_ros.campaign import launcher as L
    from fcp_gait_ros.core.config import load_config
    from fcp_gait_ros.report import results as R
    jobs = R.plan_jobs(tmp_path, ["flat"], [], snapshots=False)
    seen = {}

    def fake_run_launched(spec, out_dir, *, timeout_s=None, run_dir=None):
        seen.update(spec=spec, run_dir=run_dir)
        return {"status": "error", "error": "fcp-launch exited with exit code 1",
                "output": "line one\nsimulator died: boom"}
    monkeypatch.setattr(L, "run_launched", fake_run_launched)
    with pytest.raises(ReportError) as err:
        R._run_processes(jobs[0], load_config(overrides={"sim.perturbation.seed": R.ILLUSTRATION_SEED}))
    assert str(err.value) == "flat: fcp-launch exited with exit code 1; its last line: simulator died: boom"
    assert seen["spec"]["overrides"] == {"sim.perturbation.seed": R.ILLUSTRATION_SEED}
    assert seen["spec"]["layout"] == "processes" and seen["spec"]["scenario"]["name"] == "flat"
    assert seen["spec"]["ticks"] == round(jobs[0].duration_s / 0.01)
    assert seen["run_dir"] == Path(jobs[0].run_dir)


def test_results_refuses_another_configuration(tmp_path, capsys):
    assert report_main(["--results", "--params", "config/paper.yaml", "--docs", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "--results measures the shipped configuration" in err and "Traceback" not in err


TINY_FAMILY = """\
name: tiny
description: Three segments on flat ground for 0.3 s; success = standing.
base: flat
duration_s: 0.3
params:
  robot.segments: 3
grid:
  gait.kp: [500.0, 600.0]
repeats: 2
success:
  not_fallen: true
metrics: [forward_m]
"""


def test_results_page_from_a_campaign_and_one_run(tmp_path):
    """The whole path: a family's campaign and one illustration run give the page, with
    the family's table, its success figure and the run's figures."""
    from fcp_gait_ros.report.results import plan_jobs, run_families, run_job, write_results_md
    family = tmp_path / "tiny.yaml"
    family.write_text(TINY_FAMILY)
    (done,) = run_families([str(family)], tmp_path / "campaigns", jobs=1, progress=False)
    assert [c["n"] for c in done.aggregate["cells"]] == [2, 2]
    job = plan_jobs(tmp_path / "runs", ["flat"], [], duration_s=0.1)[0]
    res = run_job(job)
    assert res["error"] is None, res["error"]
    assert sorted(res["figures"]) == ["contacts.png", "gait.png", "heading.png", "paths.png"]
    assert load_run_dir(job.run_dir).ticks == 10
    page = tmp_path / "docs" / "results.md"
    written = write_results_md([done], [res], page, tmp_path / "docs" / "figures",
                               command="fcp-report --results --families tiny", total_wall_s=1.0)
    text = page.read_text()
    assert {p.name for p in written} == {"tiny_success.png", "flat_gait.png"}
    assert "| [tiny](#tiny) | 2 | 4 | 4/4 = 100% |" in text
    assert "### tiny" in text and "Success: not fallen." in text
    assert "| 500 | 2 | 2 | 100% |" in text                        # the cell table, per kp
    assert "![tiny: success rate per cell](figures/tiny_success.png)" in text
    assert "one run" in text and "fcp-report --results --families tiny" in text and "Machine:" in text
    # a re-run resumes: nothing runs again
    (again,) = run_families([str(family)], tmp_path / "campaigns", jobs=1, progress=False)
    assert again.outcome.ran == 0 and again.aggregate["cells"] == done.aggregate["cells"]


CAPABILITY_FAMILY = """\
name: capbox
description: Boxes 0.10 and 0.15 m high, 0.3 or 0.6 m deep; success = standing, past the box.
base: box
duration_s: 1.0
grid:
  terrain.size_m[2]: [0.10, 0.15]
ensemble:
  terrain.size_m[0]: [0.3, 0.6]
repeats: 2
success:
  not_fallen: true
  forward_m_min: 5.2
capability:
  axis: terrain.size_m[2]
  label: box height [m]
"""


def test_results_page_shows_the_capability_curve_from_the_campaign(tmp_path):
    """A family with a capability axis whose campaign is done (a synthetic runs.jsonl, so
    nothing runs): the page gets its table of pooled points and capability_<family>.png."""
    from fcp_gait_ros.campaign.family import load_family
    from fcp_gait_ros.campaign.plan import plan_family
    from fcp_gait_ros.report.results import run_families, write_results_md
    family = tmp_path / "capbox.yaml"
    family.write_text(CAPABILITY_FAMILY)
    plan = plan_family(load_family(family))
    out = tmp_path / "campaigns" / "capbox"
    out.mkdir(parents=True)
    with open(out / "runs.jsonl", "w") as f:
        for r in plan.runs:      # the 0.15 m box stops the deep-box runs
            forward = 4.0 if r.cell["terrain.size_m[2]"] == 0.15 and r.ensemble["terrain.size_m[0]"] == 0.6 else 6.0
            summary = {"fallen": False, "forward_m": forward, "lateral_m": 0.0, "heading_change_deg": 0.0,
                       "sim_time_s": 1.0, "wall_time_s": 2.0}
            f.write(json.dumps({"run_id": r.run_id, "status": "ok", "summary": summary}) + "\n")
    (done,) = run_families([str(family)], tmp_path / "campaigns", jobs=1, progress=False)
    assert done.outcome.ran == 0
    assert (out / "capability.png").is_file()
    page = tmp_path / "docs" / "results.md"
    written = write_results_md([done], [], page, tmp_path / "docs" / "figures",
                               command="fcp-report --results --families capbox", total_wall_s=1.0)
    assert {p.name for p in written} == {"capbox_success.png", "capability_capbox.png"}
    assert _is_png(tmp_path / "docs" / "figures" / "capability_capbox.png")
    text = page.read_text()
    section = text[text.index("#### capbox: capability"):]
    assert "Success rate against box height [m] (`terrain.size_m[2]`)" in section
    assert "over `terrain.size_m[0]` and the repeats" in section
    assert "| box height [m] | successes/runs | success rate | Wilson 95 % | cells pooled |" in section
    assert "| 0.1 | 4/4 | 100% | [0.51, 1.00] | 1 |" in section
    assert "| 0.15 | 2/4 | 50% | [0.15, 0.85] | 1 |" in section
    assert "![capbox: capability curve](figures/capability_capbox.png)" in section
    # a family without the axis has neither
    plain = {**done.aggregate, "family": "plain", "capability": None}
    written = write_results_md([plain], [], page, tmp_path / "docs" / "figures", command="x", total_wall_s=1.0)
    assert written == [] and "capability" not in page.read_text()


def test_results_processes_layout_without_ros_is_one_line(tmp_path, monkeypatch, capsys):
    from fcp_gait_ros.report import results as R
    real = R.importlib.util.find_spec
    monkeypatch.setattr(R.importlib.util, "find_spec", lambda name, *a: None if name == "rclpy" else real(name, *a))
    assert report_main(["--results", "--layout", "processes", "--docs", str(tmp_path),
                        "--runs-dir", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    assert "--layout processes needs ROS 2 (rclpy)" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()           # nothing ran


def test_terrain_regions_and_figures_with_them():
    from fcp_gait_ros.core.scenario import load_scenario
    from fcp_gait_ros.report.run_figures import terrain_regions
    stairs = terrain_regions(load_scenario("stairs").terrain)
    assert [(r[0], r[2]) for r in stairs] == [(1.5, 2.5), (2.5, 3.5), (3.5, 63.5)]
    (box,) = terrain_regions(load_scenario("box").terrain)
    assert box[:4] == (1.95, -1.0, 2.55, 1.0)
    assert terrain_regions(load_scenario("flat").terrain) == []
    trunk = np.array([_trunks(k)[0] for k in range(T)])
    ax = F.paths_plot(trunk, np.arange(T) * DT, regions=stairs).axes[0]
    assert [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches] == [(r[0], r[2]) for r in stairs]
    assert _legend_texts(ax).count(stairs[0][4]) == 1           # one legend entry for the treads
    ax = F.contacts_plot(trunk[:, 0, :2], [], [], regions=[box]).axes[0]
    (patch,) = ax.patches
    assert (patch.get_x(), patch.get_y(), patch.get_x() + patch.get_width(),
            patch.get_y() + patch.get_height()) == box[:4]


def test_the_results_page_runs_the_direct_families_and_a_ros_one_only_when_named():
    from fcp_gait_ros.campaign.family import list_families, load_family
    ros = [n for n in list_families() if load_family(n).layout != "direct"]
    assert "faults_processes" in ros and "faults_recorder" in ros
    assert set(default_families()) == set(list_families()) - set(ros) and "flat" in default_families()
