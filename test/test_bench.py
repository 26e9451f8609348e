"""fcp-bench smoke run: one ROS layout, 1 s of sim time, and the physics-only part
(no baseline), and the floors and the page from made-up results.

Checks that the JSON has every field with a sane value (types, ranges, consistency);
the numbers themselves are the benchmark's, not a test's: no speed thresholds here.
Also the pure parts: the latency statistics and the table.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

SECONDS = 1.0


@pytest.fixture(scope="module")
def bench(ros_env, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    path = out / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bench.cli", "--layouts", "single-process",
                           "--seconds", str(SECONDS), "--json", str(path), "--keep", str(out / "runs"),
                           "--no-baseline"],
                          env=ros_env, capture_output=True, text=True, timeout=110)
    return proc, path, out


@pytest.mark.ros
def test_smoke_run_writes_every_field(bench):
    proc, path, _ = bench
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(path.read_text())
    assert r["layouts"] == ["single-process"] and r["seconds"] == SECONDS and r["scenario"] == "flat"
    m = r["machine"]
    assert m["cores"] >= 1 and m["python"] and m["pybullet"]
    assert len(r["load_end"]) == 3
    block = r["segments"]["10"]
    assert block["trajectories_identical"] is True
    (run,) = block["runs"]
    assert run["layout"] == "single-process" and run["segments"] == 10 and run["exit_code"] == 0
    assert run["ticks"] == 100 and abs(run["sim_s"] - SECONDS) < 1e-9
    assert run["rtf"] > 0 and run["wall_s"] > 0 and run["wall_total_s"] >= run["wall_s"]
    assert abs(run["wall_ms_per_tick"] - 1e3 * run["wall_s"] / run["ticks"]) < 0.01
    assert run["cpu_s"] > 0 and 0 < run["cpu_loop_s"] <= run["cpu_s"] + 0.2
    assert run["cpu_ms_per_tick"] > 0 and run["cpu_startup_s"] is not None
    lat = run["latency_ms"]
    assert lat["count"] == 100 * 20
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"] and lat["mean"] > 0
    # a command cannot come back later than the tick took
    assert lat["max"] < 1e3 * run["wall_s"]
    assert run["deadline_misses"] == 0
    assert 10 < run["peak_rss_mb"] < 4096 and 0 < run["peak_pss_mb"] <= run["peak_rss_mb"]
    assert run["processes"] == 1                     # everything in the launcher's process
    assert 42 < run["messages_per_tick"] < 98        # on change: fewer than every message every tick
    assert len(run["trajectory_sha256"]) == 64 and run["forward_m"] > 0 and run["fallen"] is False
    assert set(run["wall_ms_per_tick_split"]) == {"legs", "simulator"}
    assert run["rtf_vs_direct"] is None              # no direct run to compare with
    assert 0 < run["physics_share"] and 0 < run["physics_share_cpu"]
    for key in ("load_before", "load_after"):
        assert len(run[key]) == 3
    ph = block["physics"]
    assert ph["ticks"] == 100 and ph["segments"] == 10
    for part in ("physics", "physics_and_states"):
        p = ph[part]
        assert p["wall_s"] > 0 and p["cpu_s"] > 0 and p["rtf"] > 0 and p["cpu_ms_per_tick"] > 0
        assert p["us_per_physics_step"] > 0
    assert ph["physics_and_states"]["cpu_ms_per_tick"] > 0
    assert r["baseline"] is None and r["structure"] == "chain"
    # without a baseline or a direct run, only the deadline misses are judged
    assert [f["floor"] for f in r["floors"]] == ["N = 10 single-process deadline misses"]
    assert r["floors"][0]["met"] is True


@pytest.mark.ros
def test_smoke_run_prints_the_table_and_keeps_the_runs(bench):
    proc, _, out = bench
    text = proc.stdout
    assert "| N  | settings  | layout" in text and "single-process" in text and "physics only" in text
    assert "load average" in text and "trajectories identical" in text
    run_dir = out / "runs" / "candidate-N10-single-process"
    assert (run_dir / "summary.json").is_file() and (run_dir / "tick_times.npz").is_file()


def test_latency_stats_ignore_missing_stamps():
    from fcp_gait_ros.sim.ticktimes import latency_stats
    pub = np.array([[1_000_000, 2_000_000], [3_000_000, 0]], dtype=np.int64)
    rec = np.array([[2_000_000, 4_000_000], [4_000_000, 5_000_000]], dtype=np.int64)
    s = latency_stats(pub, rec)
    assert s["count"] == 3 and s["max"] == 2.0 and s["p50"] == 1.0
    assert latency_stats(np.zeros((2, 2), np.int64), rec)["count"] == 0


def test_bad_options_exit_2():
    for args in (["--layouts", "nope"], ["--layouts", "groups:0"], ["--segments", "x"], ["--segments", "1"],
                 ["--seconds", "0"], ["--pairs", "-1"], ["--baseline-params", "/nonexistent.yaml"],
                 ["--param", "sim.structure:=tree"]):
        proc = subprocess.run([sys.executable, "-m", "fcp_gait_ros.bench.cli", *args], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)
        assert "fcp-bench: error:" in proc.stderr


def _run(layout, rtf, cpu, pss=100.0, fallen=False, sim_s=10.0, msgs=None):
    return {"layout": layout, "rtf": rtf, "wall_s": sim_s / rtf, "cpu_s": cpu * sim_s / 10, "cpu_ms_per_tick": cpu,
            "messages_per_tick": msgs, "latency_ms": None, "deadline_misses": 0, "peak_rss_mb": pss,
            "peak_pss_mb": pss, "processes": 1, "fallen": fallen, "sim_s": sim_s, "exit_code": 0,
            "forward_m": 1.0, "trajectory_sha256": "ab" * 32, "wall_ms_per_tick": 1e3 / rtf / 100,
            "load_before": [0.1, 0.1, 0.1]}


def _block(runs, physics_cpu):
    from fcp_gait_ros.bench.cli import _derive
    ph = {"physics": {"cpu_ms_per_tick": physics_cpu, "rtf": 3.0, "wall_s": 1.0, "cpu_s": 1.0,
                      "wall_ms_per_tick": physics_cpu},
          "physics_and_states": {"cpu_ms_per_tick": physics_cpu, "rtf": 3.0, "wall_s": 1.0, "cpu_s": 1.0}}
    b = {"runs": runs, "physics": ph}
    _derive(b)
    return b


def test_floors_are_ratios_of_the_candidate_against_the_baseline():
    from fcp_gait_ros.bench.cli import floors, floors_table, markdown
    cand = _block([_run("direct", 4.0, 2.0, msgs=61.0), _run("single-process", 3.2, 3.0, msgs=61.0),
                   _run("processes", 2.0, 5.0, 500.0, msgs=61.0)], 2.0)
    base = _block([_run("direct", 1.0, 8.0, msgs=98.0), _run("single-process", 0.6, 10.0, msgs=98.0),
                   _run("processes", 0.3, 14.0, 1700.0, msgs=98.0)], 5.0)
    base["segments"] = 10
    n20 = _block([_run("direct", 1.0, 4.0, sim_s=30.0), _run("single-process", 0.5, 7.0, sim_s=30.0, fallen=True)],
                 4.0)
    n40 = _block([_run("direct", 0.4, 9.0, sim_s=30.0), _run("single-process", 0.2, 15.0, sim_s=30.0)], 8.0)
    results = {"segments": {"10": cand, "20": n20, "40": n40}, "baseline": base}
    got = {f["floor"]: f for f in floors(results)}
    phys = got["physics-only CPU per tick, candidate / baseline"]
    assert phys["value"] == 0.4 and phys["met"] is True
    direct = got["direct RTF, candidate / baseline"]
    assert direct["value"] == 4.0 and direct["met"] is True
    assert got["single-process RTF / direct RTF"]["value"] == 0.8 and got["single-process RTF / direct RTF"]["met"]
    assert got["processes RTF / direct RTF"]["value"] == 0.5 and got["processes RTF / direct RTF"]["met"] is False
    assert got["processes peak PSS [MB]"]["met"] is True
    assert got["N = 20 walks 30 s flat in single-process without falling"]["met"] is False    # it fell
    assert got["N = 40 runs in direct"]["met"] is True
    growth = got["ROS part of the CPU per tick (single-process - direct), N = 40 / N = 10"]
    assert growth["value"] == 6.0 and growth["met"] is False       # 1 -> 6 ms: more than linear
    msgs = got["messages per tick, candidate / baseline (layouts bit-identical)"]
    assert msgs["value"] == 0.622 and msgs["met"] is False                 # 61 of 98: more than half
    results["floors"] = floors(results)
    assert "**not met**" in floors_table(results) and "**met**" in floors_table(results)
    results.update({"machine": {"cpu_model": "X", "cores": 2}, "command": "fcp-bench --segments 10,20,40",
                    "started": "s", "finished": "f", "scenario": "flat", "seconds": 10.0, "long_seconds": 30.0,
                    "baseline_params": "config/bench-baseline.yaml", "load_end": [0.1, 0.1, 0.1],
                    "process_segments": 12})
    page = markdown(results)
    assert page.count("fcp-bench --segments 10,20,40") == 2          # in the header and under "How to reproduce"
    assert "## Scaling with N" in page and "## Floors" in page


def test_the_ratio_floors_are_the_median_of_the_alternated_pairs():
    """With --pairs, physics, direct RTF and the ROS layouts are judged by the median of
    the pairs' own ratios, not by the blocks' one pass; the ROS layouts each against the
    direct run of their round."""
    from fcp_gait_ros.bench.cli import _derive, floors
    cand = _block([_run("direct", 1.0, 9.0)], 5.0)
    base = _block([_run("direct", 1.0, 9.0)], 5.0)
    pairs = {"physics": [{"candidate": 2.0, "baseline": 5.0}, {"candidate": 3.0, "baseline": 5.0},
                         {"candidate": 9.0, "baseline": 5.0}],                   # one slow run
             "direct": [{"candidate": 2.2, "baseline": 1.0}, {"candidate": 1.0, "baseline": 1.0},
                        {"candidate": 4.2, "baseline": 2.0}],
             "vs_direct": {"single-process": [{"layout": 0.8, "direct": 1.0}, {"layout": 0.2, "direct": 1.0},
                                              {"layout": 1.2, "direct": 1.5}]}}
    cand["runs"].append(_run("single-process", 0.5, 12.0))
    _derive(cand)
    results = {"segments": {"10": cand}, "baseline": base, "pairs": pairs}
    got = {f["floor"]: f for f in floors(results)}
    phys = got["physics-only CPU per tick, candidate / baseline"]
    assert phys["value"] == 0.6 and phys["met"] is False                # not 1.0, the blocks' pass
    assert "median of 3 alternated pairs" in phys["how"] and "0.400-1.800" in phys["how"]
    direct = got["direct RTF, candidate / baseline"]
    assert direct["value"] == 2.1 and direct["met"] is True
    single = got["single-process RTF / direct RTF"]
    assert single["value"] == 0.8 and single["met"] is True                  # the block's pass: 0.5
    assert "median of 3 alternated pairs" in single["how"]
    del results["pairs"]                                                     # --pairs 0: the blocks
    got = {f["floor"]: f for f in floors(results)}
    assert got["physics-only CPU per tick, candidate / baseline"]["value"] == 1.0
    assert got["direct RTF, candidate / baseline"]["value"] == 1.0
    assert got["single-process RTF / direct RTF"]["value"] == 0.5
