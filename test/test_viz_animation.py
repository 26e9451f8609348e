"""The moving picture: ``fcp-launch --animation`` renders frames during the run (without
changing it) and ``fcp-report RUN_DIR --animation`` encodes them into a GIF of the
expected frame count and size, with the sim time stamped on each frame."""
from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from fcp_gait_ros.launch import cli as launch_cli
from fcp_gait_ros.report import cli as report_cli
from fcp_gait_ros.report.animation import MIN_FRAME_MS, frame_plan
from fcp_gait_ros.sim.animation import FRAME_HEIGHT, FRAME_WIDTH, read_frames

DURATION_S = 2.0
FPS = 5


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A 2 s direct run with the animation and the same run without it."""
    out = {}
    for name, extra in (("animated", ["--animation", str(FPS)]), ("plain", [])):
        run_dir = tmp_path_factory.mktemp(name)
        rc = launch_cli.main(["--layout", "direct", "--scenario", "turn", "--duration", str(DURATION_S),
                              "--run-dir", str(run_dir), "--quiet", *extra])
        assert rc == 0
        out[name] = run_dir
    return out


def test_animation_frames_and_unchanged_trajectory(runs):
    times, images, fps = read_frames(runs["animated"] / "animation.npz")
    assert fps == FPS
    assert times == [round(k / FPS, 3) for k in range(int(DURATION_S * FPS))]   # ticks 0, 20, ..., 180
    assert all(im.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3) and im.dtype == np.uint8 for im in images)
    assert not np.array_equal(images[0], images[-1])          # the camera follows a moving robot
    assert not (runs["plain"] / "animation.npz").exists()
    sha = [json.loads((runs[k] / "summary.json").read_text())["trajectory_sha256"] for k in ("animated", "plain")]
    assert sha[0] == sha[1]


def test_report_writes_the_gif(runs, capsys):
    run_dir = runs["animated"]
    assert report_cli.main([str(run_dir), "--animation"]) == 0
    gif = run_dir / "animation.gif"
    assert str(gif) in capsys.readouterr().out
    assert gif.stat().st_size <= 3_000_000
    with Image.open(gif) as im:
        assert im.size == (FRAME_WIDTH, FRAME_HEIGHT)
        assert im.n_frames == int(DURATION_S * FPS)
        assert im.info["duration"] == 1000 // FPS
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
    # the sim time is stamped top left, on a white label: it differs between frames
    corner = [f[2:20, 2:120] for f in frames]
    assert all((c == 255).all(axis=2).mean() > 0.3 for c in corner)
    assert not np.array_equal(corner[0], corner[1])


def test_speed_drops_frames_not_below_the_shortest_gif_delay():
    assert frame_plan(10, 5.0, 1.0) == (list(range(10)), 200)
    assert frame_plan(10, 5.0, 3.0) == (list(range(10)), 70)
    keep, ms = frame_plan(10, 10.0, 4.0)                     # 25 ms a frame would be too short
    assert keep == [0, 2, 4, 6, 8] and ms == 50 >= MIN_FRAME_MS


def test_a_run_without_frames_is_re_rendered(tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert launch_cli.main(["--layout", "direct", "--scenario", "flat", "--duration", "0.5", "--run-dir",
                            str(run_dir), "--quiet"]) == 0
    assert report_cli.main([str(run_dir), "--animation"]) == 0
    err = capsys.readouterr().err
    assert "re-running flat" in err and "the same trajectory as the recorded run" in err
    with Image.open(run_dir / "animation.gif") as im:
        assert im.n_frames == 3                              # ticks 0, 20, 40 of 50


def test_bad_animation_rate_is_a_usage_error(tmp_path, capsys):
    assert launch_cli.main(["--layout", "direct", "--duration", "0.1", "--run-dir", str(tmp_path / "r"),
                            "--animation", "0"]) == 2
    assert "--animation" in capsys.readouterr().err
    assert launch_cli.main(["--layout", "direct", "--duration", "0.1", "--run-dir", str(tmp_path / "r"),
                            "--foxglove"]) == 2
    assert "--foxglove needs a ROS layout" in capsys.readouterr().err


def test_mp4_without_ffmpeg_is_a_clear_error(monkeypatch, tmp_path):
    from fcp_gait_ros.report import animation
    from fcp_gait_ros.report.errors import ReportError
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    frame = np.zeros((FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
    with pytest.raises(ReportError, match="ffmpeg"):
        animation.encode_mp4([0.0], [frame], tmp_path / "a.mp4", fps=5.0)
    with pytest.raises(ReportError, match="speed"):
        frame_plan(3, 5.0, 0.0)
