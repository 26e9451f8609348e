"""fcp-campaign (fcp_gait_ros.campaign): family schema errors, grid expansion, the Wilson
interval, resuming a killed campaign, runs that raise, the outputs' data, and the local
pool and Dask paths giving the same runs as this process.

Runs are tiny (3 segments, 0.4 s: about 0.15 s each); the whole file takes about 30 s
on an idle 2-core machine (most of it starting the process pool and the two-worker Dask
cluster, each in a subprocess of its own, so that multiprocessing's resource tracker
ends with it).

The perturbation key ``sim.perturbation.seed`` may not exist in the configuration yet;
then the fixture ``seed_key`` lets the campaign set ``sim.gravity_mps2`` instead
(8 + repeat: 9, 10, 11 m/s^2), which also changes the trajectory, so the plumbing of
seeds into runs is tested either way.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import matplotlib.pyplot as plt
import pytest
import yaml

from fcp_gait_ros.campaign import cli, runner
from fcp_gait_ros.campaign import plan as plan_mod
from fcp_gait_ros.campaign.family import FamilyError, list_families, load_family, parse_family
from fcp_gait_ros.campaign.outputs import (
    campaign_aggregate,
    capability_figure,
    figure_series,
    success_figure,
    write_outputs,
)
from fcp_gait_ros.campaign.plan import plan_family, set_path
from fcp_gait_ros.campaign.results import ResultsError, ResultsFile
from fcp_gait_ros.campaign.stats import failed_criteria, wilson_interval
from fcp_gait_ros.core.config import default_config_path, load_yaml_params

ROOT = Path(__file__).resolve().parent.parent


def _has_key(key: str) -> bool:
    node = load_yaml_params(default_config_path())
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


@pytest.fixture
def seed_key(monkeypatch) -> str:
    """The config key the repeats set: the real perturbation key once it exists."""
    if _has_key(plan_mod.SEED_KEY):
        return plan_mod.SEED_KEY
    monkeypatch.setattr(plan_mod, "SEED_KEY", STAND_IN_KEY)
    return STAND_IN_KEY


#: What the repeats set while the configuration has no perturbation key.
STAND_IN_KEY = "sim.gravity_mps2"


TINY = {
    "name": "tiny", "description": "plumbing", "base": "turn", "duration_s": 0.4,
    "params": {"robot.segments": 3},
    "grid": {"gait.kp": [300.0, 400.0]},
    "repeats": 3, "seed_offset": 8,
    "success": {"not_fallen": True, "forward_m_min": 0.1},
    "metrics": ["forward_m", "heading_change_deg"],
}


def write_family(tmp_path: Path, data: dict, name: str = "family.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run_cli(capsys, *args) -> tuple[int, str]:
    rc = cli.main([str(a) for a in args])
    return rc, capsys.readouterr().err


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


# ------------------------------------------------------------------ schema errors

@pytest.mark.parametrize("change, key, hint", [
    ({"repeat": 3}, "repeat", "did you mean 'repeats'?"),
    ({"success": {"not_falen": True}}, "success.not_falen", "did you mean 'success.not_fallen'?"),
    ({"success": {"forward_min": 1.0}}, "success.forward_min", "did you mean 'success.forward_m_min'?"),
    ({"success": {"phases": [{"index": 1, "heading_min": 30}]}}, "success.phases[0].heading_min",
     "did you mean 'success.phases[0].heading_change_deg_min'?"),
    ({"metrics": ["forward_mm"]}, "metrics", "did you mean 'forward_m'?"),
    ({"repeats": 0}, "repeats", "greater than or equal to 1"),
    ({"base": "stairz"}, "base", "did you mean 'stairs'?"),
    ({"grid": {"gait.kp": {"rnge": [1, 2]}}}, "grid.gait.kp.rnge", "did you mean 'range'?"),
    ({"grid": {"gait.kp": {"range": [3, 1]}}}, "grid.gait.kp.range", "is empty"),
    ({"grid": {"gait.kp": []}}, "grid.gait.kp", "non-empty list"),
])
def test_schema_errors_name_the_key_and_the_nearest_valid_one(tmp_path, change, key, hint):
    path = write_family(tmp_path, {**TINY, **change})
    with pytest.raises(FamilyError) as exc:
        load_family(path)
    assert exc.value.key == key and exc.value.source == str(path)
    assert hint in str(exc.value)


@pytest.mark.parametrize("change, key, hint", [
    ({"grid": {"gait.kpp": [1.0]}}, "grid.gait.kpp", "did you mean 'gait.kp'?"),
    ({"grid": {"gait.kp": [300.0, -1.0]}}, "grid.gait.kp", "must be > 0"),
    ({"grid": {"terrain.rise_m": [0.1]}}, "grid.terrain.rise_m", "unknown key"),          # flat base
    ({"grid": {"commands[1].command": ["sideways"]}}, "grid.commands[1].command", "unknown command"),
    ({"grid": {"commands[9].t": [1.0]}}, "grid.commands[9].t", "not in the base scenario"),
    ({"params": {"robot.segments": 3, "sim.perturbation.seed": 4}}, "params.sim.perturbation.seed",
     "set by the campaign"),
    ({"success": {"all_on_top": True}}, "success.all_on_top", "needs an ascending stairs terrain"),
    ({"success": {"all_past": True}}, "success.all_past", "needs a box or a descending stairs terrain"),
    ({"success": {"end_when_met": True}}, "success.end_when_met", "asks for neither"),
    ({"success": {"phases": [{"index": 1, "heading_change_deg_min": 30}]}}, "success.phases[0].index",
     "1 command phase(s) within 0.4 s"),
])
def test_cells_are_checked_against_the_scenario_and_config_schemas(tmp_path, seed_key, change, key, hint):
    data = {**TINY, **change}
    if change.get("params", {}).get("sim.perturbation.seed"):
        data["params"] = {**data["params"], seed_key: 4}
        key = f"params.{seed_key}"
    with pytest.raises(FamilyError) as exc:
        plan_family(load_family(write_family(tmp_path, data)))
    assert exc.value.key == key and hint in str(exc.value)


def test_a_bad_family_file_is_one_line_naming_file_and_key_and_exit_2(tmp_path, capsys, seed_key):
    path = write_family(tmp_path, {**TINY, "grid": {"gait.kpp": [1.0]}})
    rc, err = run_cli(capsys, path, "--out", tmp_path / "out")
    errors = [line for line in err.splitlines() if line.startswith("fcp-campaign: error")]
    assert rc == 2 and len(errors) == 1
    assert f"{path}: grid.gait.kpp: unknown key" in errors[0]
    assert not (tmp_path / "out").exists()
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    rc, err = run_cli(capsys, tmp_path / "bad.yaml")
    assert rc == 2 and f"{tmp_path / 'bad.yaml'}: <file>: not valid YAML: line 2" in err
    assert len(err.strip().splitlines()) == 1


def test_every_shipped_family_plans(seed_key):
    names = list_families()
    assert names == ["box", "drop", "faults_processes", "faults_recorder", "flat", "lost_leg", "lost_two_legs",
                     "rough", "stairs", "stairs_down", "steering", "steering_rough", "steering_straight", "turn"]
    for name in names:
        plan = plan_family(load_family(name))
        assert plan.runs and all(r.overrides[seed_key] >= 1 for r in plan.runs)


# ------------------------------------------------------------------ grid expansion

def test_grid_expansion_cells_ensemble_seeds_and_run_ids(tmp_path, seed_key):
    data = {**TINY, "base": "rough", "params": {"robot.segments": 3},
            "grid": {"terrain.amplitude_m": {"range": [0.02, 0.05, 0.01]}, "gait.kp": [300.0, 400.0]},
            "ensemble": {"terrain.seed": {"range": [1, 4]}}, "repeats": 2, "seed_offset": 8}
    plan = plan_family(load_family(write_family(tmp_path, data)))
    assert [c.values for c in plan.cells] == [
        {"terrain.amplitude_m": a, "gait.kp": k} for a in (0.02, 0.03, 0.04) for k in (300.0, 400.0)]
    cell = plan.cells[3]
    assert cell.label == "terrain.amplitude_m=0.03, gait.kp=400.0"
    assert len(cell.runs) == 3 * 2
    assert [(r.ensemble["terrain.seed"], r.seed) for r in cell.runs] == [
        (s, 8 + r) for s in (1, 2, 3) for r in (1, 2)]
    run = cell.runs[5]
    assert run.scenario["terrain"]["amplitude_m"] == 0.03 and run.scenario["terrain"]["seed"] == 3
    assert run.overrides == {"robot.segments": 3, "gait.kp": 400.0, seed_key: 10}
    assert run.ticks == 40
    assert len({r.run_id for r in plan.runs}) == len(plan.runs) == 36
    # --repeats, --duration and --cell replace the file's
    small = plan_family(load_family(write_family(tmp_path, data)), repeats=1, duration_s=0.2,
                        only={"gait.kp": [300.0], "terrain.seed": [2]})
    assert [c.values["gait.kp"] for c in small.cells] == [300.0] * 3
    assert [(r.ensemble, r.seed, r.ticks) for r in small.runs] == [({"terrain.seed": 2}, 9, 20)] * 3
    # two values of one key are alternatives (--cell K=A --cell K=B), keys must all match
    both = plan_family(load_family(write_family(tmp_path, data)), repeats=1,
                       only={"gait.kp": [300.0, 400.0], "terrain.seed": [2]})
    assert sorted({c.values["gait.kp"] for c in both.cells}) == [300.0, 400.0]
    assert {r.ensemble["terrain.seed"] for r in both.runs} == {2}
    with pytest.raises(FamilyError, match="not one of its values"):
        plan_family(load_family(write_family(tmp_path, data)), only={"gait.kp": [300.0, 123.0]})


def test_cell_options_of_one_key_are_alternatives():
    """--cell K=A --cell K=B keeps both values of K (before, the last replaced the first)."""
    assert cli._parse_cells(["terrain.rise_m=0.2", "terrain.rise_m=0.25", "terrain.steps=3"]) == {
        "terrain.rise_m": [0.2, 0.25], "terrain.steps": [3]}
    with pytest.raises(FamilyError, match="expected KEY=VALUE"):
        cli._parse_cells(["terrain.rise_m"])


def test_range_and_indexed_scenario_keys():
    fam = parse_family({**TINY, "grid": {"gait.kp": {"range": [1, 7, 2]}, "terrain.x": {"range": [0.1, 0.4, 0.1]}}})
    assert fam.grid == {"gait.kp": [1, 3, 5], "terrain.x": [0.1, 0.2, 0.3]}
    mapping = {"terrain": {"size_m": [0.5, 2.0, 0.15]}, "commands": [{"t": 0.0, "command": "forward"}]}
    set_path(mapping, "terrain.size_m[2]", 0.1)
    set_path(mapping, "commands[0].command", "left")
    assert mapping == {"terrain": {"size_m": [0.5, 2.0, 0.1]}, "commands": [{"t": 0.0, "command": "left"}]}


# ------------------------------------------------------------------ statistics and criteria

@pytest.mark.parametrize("k, n, lo, hi", [
    # Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3 (Wilson score)
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718),
    (5, 10, 0.2366, 0.7634), (10, 10, 0.7225, 1.0),
])
def test_wilson_interval_matches_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


def test_wilson_interval_of_no_runs_is_none():
    assert wilson_interval(0, 0) is None
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_failed_criteria_names_each_missed_criterion():
    fam = parse_family({**TINY, "success": {"not_fallen": True, "forward_m_min": 1.0, "abs_lateral_m_max": 0.5,
                                            "abs_heading_change_deg_max": 20.0,
                                            "phases": [{"index": 1, "heading_change_deg_min": 30.0},
                                                       {"index": 2, "forward_m_min": 0.0}]}})
    summary = {"fallen": True, "forward_m": 0.5, "lateral_m": -0.7, "heading_change_deg": -25.0,
               "all_on_top_at_s": None,
               "phases": [{"forward_m": 0.4, "heading_change_deg": 0.0}, {"forward_m": 0.1, "heading_change_deg": 12.0}]}
    assert failed_criteria(summary, fam.success) == [
        "not_fallen", "forward_m_min", "abs_heading_change_deg_max", "abs_lateral_m_max",
        "phases[1].heading_change_deg_min", "phases[2].missing"]
    good = {**summary, "fallen": False, "forward_m": 1.5, "lateral_m": 0.2, "heading_change_deg": 5.0,
            "phases": [summary["phases"][0], {"forward_m": 0.1, "heading_change_deg": 31.0}, {"forward_m": 0.3,
                                                                                              "heading_change_deg": 0}]}
    assert failed_criteria(good, fam.success) == []


# ------------------------------------------------------------------ running, resuming

def test_repeats_reach_the_run_and_a_killed_campaign_resumes(tmp_path, capsys, seed_key, monkeypatch):
    family = write_family(tmp_path, TINY)
    fresh, resumed = tmp_path / "fresh", tmp_path / "resumed"
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", fresh, "--quiet")
    assert rc == 0, err
    runs = lines(fresh / "runs.jsonl")
    assert len(runs) == 6 and all(r["status"] == "ok" for r in runs)
    assert sorted((r["cell"]["gait.kp"], r["seed"]) for r in runs) == [(k, s) for k in (300.0, 400.0) for s in (9, 10, 11)]
    shas = {r["run_id"]: r["summary"]["trajectory_sha256"] for r in runs}
    per_cell = [{r["summary"]["trajectory_sha256"] for r in runs if r["cell"]["gait.kp"] == k} for k in (300.0, 400.0)]
    assert [len(s) for s in per_cell] == [3, 3], "the repeats' seed must change the run"

    # a campaign killed after 2 runs, while writing the third line
    resumed.mkdir()
    text = (fresh / "runs.jsonl").read_text().splitlines(keepends=True)
    (resumed / "runs.jsonl").write_text("".join(text[:2]) + text[2][:57])
    executed = []
    real_execute = runner.execute

    def spy(spec, stop=None):
        executed.append(spec["run_id"])
        return real_execute(spec, stop)
    monkeypatch.setattr(runner, "execute", spy)
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", resumed, "--quiet")
    assert rc == 0, err
    assert "the last line was torn" in err and "2 already in" in err and "4 to run" in err
    assert (resumed / "runs.jsonl.corrupt").read_text() == text[2][:57] + "\n"
    done_before = {json.loads(t)["run_id"] for t in text[:2]}
    assert sorted(executed) == sorted(set(shas) - done_before)
    after = (resumed / "runs.jsonl").read_text()
    assert after.startswith("".join(text[:2]))
    assert {r["run_id"]: r["summary"]["trajectory_sha256"] for r in lines(resumed / "runs.jsonl")} == shas
    cells = [json.loads((d / "cells.json").read_text())["cells"] for d in (fresh, resumed)]
    assert cells[0] == cells[1]
    forward = [r["summary"]["forward_m"] for r in runs if r["cell"]["gait.kp"] == 300.0]
    assert cells[0][0]["n"] == 3 and cells[0][0]["missing"] == 0
    assert cells[0][0]["successes"] == sum(f >= 0.1 for f in forward)

    # a third run has nothing left to do
    executed.clear()
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", resumed, "--quiet")
    assert rc == 0 and executed == [] and "0 to run" in err


def test_param_lays_a_setting_over_the_family_as_runs_of_its_own(tmp_path, capsys, seed_key, monkeypatch):
    """--param KEY:=VALUE: every run of the family gets the setting (its run ids differ
    from the family's, so a variant never resumes into the family's runs), cells.json
    names it, and the default folder is the family's name with the setting's hash.  A key
    the family varies, or a malformed item, is a usage error naming it."""
    family = write_family(tmp_path, {**TINY, "repeats": 1, "grid": {"gait.kp": [300.0]}})
    monkeypatch.chdir(tmp_path)
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", tmp_path / "base", "--quiet")
    assert rc == 0, err
    rc, err = run_cli(capsys, family, "--jobs", "1", "--quiet", "--param", "gait.kd:=7.0",
                      "--param", "gait.fore_ready_latch:=true")
    assert rc == 0, err
    assert "laid over the family's params: gait.kd: 7.0, gait.fore_ready_latch: true" in err
    (variant,) = (tmp_path / "runs" / "campaigns").iterdir()
    assert variant.name.startswith("tiny+") and len(variant.name) == len("tiny+") + 8
    base, runs = lines(tmp_path / "base" / "runs.jsonl"), lines(variant / "runs.jsonl")
    assert len(runs) == 1 and runs[0]["status"] == "ok"
    assert runs[0]["run_id"] != base[0]["run_id"]
    assert runs[0]["summary"]["trajectory_sha256"] != base[0]["summary"]["trajectory_sha256"]
    params = json.loads((variant / "cells.json").read_text())["params"]
    assert params == {"robot.segments": 3, "gait.kd": 7.0, "gait.fore_ready_latch": True}
    rc, err = run_cli(capsys, family, "--param", "gait.kp:=500.0", "--dry-run")
    assert rc == 2 and "grid.gait.kp" in err and "--param gait.kp: the family varies it" in err
    rc, err = run_cli(capsys, family, "--param", "gait.kd=7.0", "--dry-run")
    assert rc == 2 and "--param" in err and "expected key:=value" in err
    rc, err = run_cli(capsys, family, "--param", "gait.kdd:=7.0", "--dry-run")
    assert rc == 2 and "gait.kdd" in err


def test_a_damaged_line_that_is_not_the_last_is_an_error(tmp_path):
    path = tmp_path / "runs.jsonl"
    path.write_text('{"run_id": "a"}\n{"run_id": \n{"run_id": "b"}\n')
    with pytest.raises(ResultsError, match="line 2"):
        ResultsFile(path).load()


def test_a_run_that_raises_is_recorded_as_an_error_not_a_crash(tmp_path, capsys, seed_key, monkeypatch):
    family = write_family(tmp_path, {**TINY, "repeats": 2})
    real = runner.run_scenario

    def flaky(cfg, scenario, **kw):
        if cfg.robot.segments == 3 and cfg.gait.kp == 400.0 and _seed(cfg, seed_key) == 10:
            raise RuntimeError("simulated blow-up")
        return real(cfg, scenario, **kw)
    monkeypatch.setattr(runner, "run_scenario", flaky)
    out = tmp_path / "out"
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", out, "--quiet")
    assert rc == 1 and "1 run(s) raised" in err and "simulated blow-up" in err
    records = lines(out / "runs.jsonl")
    bad = [r for r in records if r["status"] == "error"]
    assert len(records) == 4 and len(bad) == 1
    assert bad[0]["cell"] == {"gait.kp": 400.0} and bad[0]["seed"] == 10
    assert "RuntimeError: simulated blow-up" in bad[0]["error"] and "flaky" in bad[0]["traceback"]
    cells = {c["label"]: c for c in json.loads((out / "cells.json").read_text())["cells"]}
    assert (cells["gait.kp=400.0"]["n"], cells["gait.kp=400.0"]["errors"]) == (1, 1)
    assert (cells["gait.kp=300.0"]["n"], cells["gait.kp=300.0"]["errors"]) == (2, 0)
    assert "| 400 | 1 | 1 | 100% | [0.21, 1.00] | 1 |" in (out / "cells.md").read_text()
    # kept on resume; --retry-errors runs it again
    monkeypatch.setattr(runner, "run_scenario", real)
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", out, "--quiet")
    assert rc == 1 and "0 to run" in err
    rc, err = run_cli(capsys, family, "--jobs", "1", "--out", out, "--quiet", "--retry-errors")
    assert rc == 0 and "1 to run" in err
    cells = {c["label"]: c for c in json.loads((out / "cells.json").read_text())["cells"]}
    assert (cells["gait.kp=400.0"]["n"], cells["gait.kp=400.0"]["errors"]) == (2, 0)


def _seed(cfg, key: str):
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


#: fcp-campaign in a subprocess (the pool's and the cluster's multiprocessing resource
#: tracker ends with it), with the seed key of this test; ``--local-cluster`` starts a
#: Dask LocalCluster of two worker processes, runs the campaign on it and runs it again
#: (a resume: nothing left to run).
_SUBPROCESS = r"""
import sys
if __name__ == "__main__":
    import fcp_gait_ros.campaign.plan as plan
    plan.SEED_KEY = sys.argv[1]
    from fcp_gait_ros.campaign.cli import main
    args = sys.argv[2:]
    if args[0] == "--local-cluster":
        from distributed import LocalCluster
        with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                          host="127.0.0.1") as cluster:
            rc = main([*args[1:], "--scheduler", cluster.scheduler_address])
            rc = rc or main([*args[1:], "--scheduler", cluster.scheduler_address])
    else:
        rc = main(args)
    sys.exit(rc)
"""


def run_subprocess(seed_key: str, *args) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, "-c", _SUBPROCESS, seed_key, *map(str, args)],
                          capture_output=True, text=True, timeout=110, cwd=ROOT)
    return proc.returncode, proc.stderr


def _shas(out: Path) -> dict:
    return {r["run_id"]: r["summary"]["trajectory_sha256"] for r in lines(out / "runs.jsonl")}


@pytest.fixture(scope="module")
def serial_runs(tmp_path_factory):
    """The reference: the family of the pool and cluster tests run in this process."""
    tmp = tmp_path_factory.mktemp("serial")
    mp = pytest.MonkeyPatch()
    try:
        if not _has_key(plan_mod.SEED_KEY):
            mp.setattr(plan_mod, "SEED_KEY", STAND_IN_KEY)
        family = write_family(tmp, {**TINY, "repeats": 2})
        assert cli.main([str(family), "--jobs", "1", "--out", str(tmp / "out"), "--quiet"]) == 0
        return family, plan_mod.SEED_KEY, _shas(tmp / "out")
    finally:
        mp.undo()


def test_the_process_pool_gives_the_runs_of_this_process(tmp_path, serial_runs):
    family, key, shas = serial_runs
    rc, err = run_subprocess(key, family, "--jobs", "2", "--out", tmp_path / "pool")
    assert rc == 0 and "on 2 local worker processes" in err, err
    assert "tiny: 100%" in err                                       # the progress bar
    assert len(shas) == 4 and _shas(tmp_path / "pool") == shas
    assert len({r["pid"] for r in lines(tmp_path / "pool" / "runs.jsonl")}) == 2


def test_a_dask_cluster_of_two_workers_gives_the_runs_of_this_process(tmp_path, serial_runs):
    family, key, shas = serial_runs
    rc, err = run_subprocess(key, "--local-cluster", family, "--out", tmp_path / "dask")
    assert rc == 0, err
    assert err.count("on the Dask cluster at tcp://127.0.0.1:") == 2, err
    assert "tiny: 100%" in err and "4 to run" in err and "0 to run" in err   # progress; resumed
    assert _shas(tmp_path / "dask") == shas
    assert all(r["pid"] is not None and r["host"] for r in lines(tmp_path / "dask" / "runs.jsonl"))


def _children(pid: int) -> set[int]:
    try:
        return {int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()}
    except OSError:
        return set()


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_sigterm_stops_the_campaign_and_its_workers_and_keeps_the_finished_runs(tmp_path, serial_runs):
    """kill PID (a batch system's time limit) stops a pool campaign as Ctrl-C does: exit 130,
    the resume hint, no worker left running, a results file that resumes."""
    import os
    import signal
    import time
    _, key, _ = serial_runs
    family = write_family(tmp_path, {**TINY, "duration_s": 60.0, "repeats": 2})
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", _SUBPROCESS, key, str(family), "--jobs", "2", "--out",
                             str(out), "--quiet"], stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        deadline = time.monotonic() + 60.0
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = {c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()}
        assert len(workers) == 2, "the pool's two workers did not start"
        time.sleep(2.0)                                   # the workers are in their runs
        os.kill(proc.pid, signal.SIGTERM)
        err = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    assert "interrupted" in err and "re-run the same command to resume" in err and "Traceback" not in err
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    left = [w for w in workers if _alive(w)]
    for w in left:                                        # by PID, so that a failure leaves none behind
        os.kill(w, signal.SIGKILL)
    assert not left, "a worker outlived its campaign"
    results = ResultsFile(out / "runs.jsonl")
    results.load()
    assert results.torn is None                           # no half-written line to set aside


# ------------------------------------------------------------------ outputs

def _agg(cells: list[tuple[dict, int, int]], varied: list[str]) -> dict:
    out = []
    for values, k, n in cells:
        lo, hi = wilson_interval(k, n)
        out.append({"cell": values, "label": ", ".join(f"{a}={b}" for a, b in values.items()), "n": n,
                    "successes": k, "success_rate": k / n, "wilson95": [lo, hi]})
    return {"family": "synthetic", "varied": varied, "cells": out}


def test_the_figure_shows_one_line_per_value_of_the_second_key_with_wilson_bars(tmp_path):
    agg = _agg([({"rise": 0.1, "kp": 300}, 5, 5), ({"rise": 0.2, "kp": 300}, 2, 5),
                ({"rise": 0.1, "kp": 400}, 4, 5), ({"rise": 0.2, "kp": 400}, 0, 5)], ["rise", "kp"])
    data = figure_series(agg)
    assert data["x_key"] == "rise" and list(data["series"]) == ["kp=300", "kp=400"]
    fig = success_figure(agg)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "rise"
    bars = ax.containers
    assert len(bars) == 2
    for container, rates, (k_lo, k_hi) in zip(bars, ([1.0, 0.4], [0.8, 0.0]), ((5, 2), (4, 0))):
        line, _, (segments,) = container.lines
        assert list(line.get_ydata()) == pytest.approx(rates)
        ends = [(seg[0][1], seg[1][1]) for seg in segments.get_segments()]
        assert ends[0] == pytest.approx(wilson_interval(k_lo, 5)) and ends[1] == pytest.approx(wilson_interval(k_hi, 5))
        assert list(line.get_xdata()) == pytest.approx([0.1, 0.2], abs=0.01)   # nudged apart
    fig.savefig(tmp_path / "f.png")
    assert matplotlib.image.imread(tmp_path / "f.png").shape == (420, 640, 4)


# ------------------------------------------------------------------ the capability curve

@pytest.mark.parametrize("change, key, hint", [
    ({"capability": {"axis": "gait.kq"}}, "capability.axis", "not a grid key (did you mean 'gait.kp'?)"),
    ({"ensemble": {"terrain.seed": [1, 2]}, "capability": {"axis": "terrain.seed"}}, "capability.axis",
     "an ensemble key"),
    ({"grid": {"commands[0].command": ["forward", "left"]}, "capability": {"axis": "commands[0].command"}},
     "capability.axis", "not numbers ('forward')"),
    ({"grid": {"gait.kp": [300.0], "gait.flag": [True, False]}, "capability": {"axis": "gait.flag"}},
     "capability.axis", "not numbers (True)"),
    ({"capability": {"axis": "gait.kp", "series": "gait.kd"}}, "capability.series", "neither a grid nor an ensemble key"),
    ({"capability": {"axis": "gait.kp", "series": "gait.kp"}}, "capability.series", "is the axis itself"),
    ({"capability": {"axis": "gait.kp", "lable": "gain"}}, "capability.lable", "did you mean 'capability.label'?"),
    ({"capability": {"label": "gain"}}, "capability.axis", "missing key"),
])
def test_a_bad_capability_axis_is_a_named_error(tmp_path, change, key, hint):
    path = write_family(tmp_path, {**TINY, **change})
    with pytest.raises(FamilyError) as exc:
        load_family(path)
    assert exc.value.key == key and exc.value.source == str(path)
    assert hint in str(exc.value)


def test_the_terrain_families_name_their_capability_axis():
    axes = {name: load_family(name).capability for name in ("stairs", "box", "rough")}
    assert {n: c.axis for n, c in axes.items()} == {
        "stairs": "terrain.rise_m", "box": "terrain.size_m[2]", "rough": "terrain.amplitude_m"}


#: stairs: rise x steps x run cells, the width pooled as an ensemble, 2 repeats: 32 runs
CAPABILITY_FAMILY = {
    "name": "capstairs", "base": "stairs", "duration_s": 1.0,
    "grid": {"terrain.rise_m": [0.2, 0.1], "terrain.steps": [3, 5], "terrain.run_m": [0.6, 1.0]},
    "ensemble": {"terrain.width_m": [10.0, 20.0]}, "repeats": 2,
    "success": {"not_fallen": True, "all_on_top": True},
    "capability": {"axis": "terrain.rise_m", "label": "step height [m]", "series": "terrain.steps",
                   "series_label": "steps"},
}


def _synthetic_summary(spec) -> dict:
    """A made-up run: at rise 0.2 every repeat 1 falls, and five steps of 0.6 m run keep the
    body off the top tread; everything else climbs."""
    v = {**spec.cell, **spec.ensemble}
    repeat = spec.seed                        # seed_offset 0
    fallen = v["terrain.rise_m"] == 0.2 and repeat == 1
    on_top = None if v["terrain.rise_m"] == 0.2 and v["terrain.steps"] == 5 and v["terrain.run_m"] == 0.6 else 40.0
    return {"fallen": fallen, "all_on_top_at_s": on_top, "forward_m": 5.0, "lateral_m": 0.0,
            "heading_change_deg": 0.0, "sim_time_s": 1.0, "wall_time_s": 1.0}


def _synthetic_results(plan, path: Path) -> None:
    """runs.jsonl of the plan with made-up summaries: the first run of the (0.1 m, 3 steps)
    point raised, the second is missing; every line claims success (criteria are evaluated
    from the summaries, not taken from the file)."""
    first = [r for r in plan.runs if r.cell["terrain.rise_m"] == 0.1 and r.cell["terrain.steps"] == 3]
    with open(path, "w") as f:
        for spec in plan.runs:
            if spec is first[1]:
                continue
            rec = {"run_id": spec.run_id, "cell": spec.cell, "ensemble": spec.ensemble, "seed": spec.seed,
                   "status": "ok", "success": True, "failed": [], "summary": _synthetic_summary(spec)}
            if spec is first[0]:
                rec = {**rec, "status": "error", "error": "RuntimeError: boom"}
                del rec["summary"]
            f.write(json.dumps(rec) + "\n")


def test_the_capability_curve_pools_cells_and_ensemble_with_wilson_intervals(tmp_path, seed_key):
    plan = plan_family(load_family(write_family(tmp_path, CAPABILITY_FAMILY)))
    assert len(plan.runs) == 32
    _synthetic_results(plan, tmp_path / "runs.jsonl")
    records = ResultsFile(tmp_path / "runs.jsonl").load()
    agg = campaign_aggregate(plan, records, command=["test"])
    cap = agg["capability"]
    assert cap["axis"] == "terrain.rise_m" and cap["series"] == "terrain.steps"
    assert cap["pooled"] == ["terrain.run_m", "terrain.width_m"]
    got = [(p["series"], p["x"], p["successes"], p["n"], p["errors"], p["missing"], p["cells"]) for p in cap["points"]]
    assert got == [(3, 0.1, 6, 6, 1, 1, 2), (3, 0.2, 4, 8, 0, 0, 2),      # series in grid order, x ascending
                   (5, 0.1, 8, 8, 0, 0, 2), (5, 0.2, 2, 8, 0, 0, 2)]
    wilson = [v for p in cap["points"] for v in p["wilson95"]]
    assert wilson == pytest.approx([0.6097, 1.0, 0.2152, 0.7848, 0.6756, 1.0, 0.0715, 0.5907], abs=5e-5)
    assert [p["success_rate"] for p in cap["points"]] == pytest.approx([1.0, 0.5, 1.0, 0.25])
    # the points are the cells' own counts, pooled
    for p in cap["points"]:
        cells = [c for c in agg["cells"] if c["cell"]["terrain.rise_m"] == p["x"]
                 and c["cell"]["terrain.steps"] == p["series"]]
        assert (sum(c["successes"] for c in cells), sum(c["n"] for c in cells)) == (p["successes"], p["n"])
    # an ensemble key as the series, and no series at all
    by_width = campaign_aggregate(plan_family(load_family(write_family(tmp_path, {
        **CAPABILITY_FAMILY, "capability": {"axis": "terrain.rise_m", "series": "terrain.width_m"}}))),
        records, command=["test"])["capability"]
    assert [(p["series"], p["x"], p["successes"], p["n"]) for p in by_width["points"]] == [
        (10.0, 0.1, 6, 6), (10.0, 0.2, 3, 8), (20.0, 0.1, 8, 8), (20.0, 0.2, 3, 8)]
    assert by_width["pooled"] == ["terrain.steps", "terrain.run_m"] and by_width["label"] == "terrain.rise_m"
    alone = campaign_aggregate(plan_family(load_family(write_family(tmp_path, {
        **CAPABILITY_FAMILY, "capability": {"axis": "terrain.rise_m"}}))), records, command=["test"])["capability"]
    assert [(p["series"], p["x"], p["successes"], p["n"], p["cells"]) for p in alone["points"]] == [
        (None, 0.1, 14, 14, 4), (None, 0.2, 6, 16, 4)]
    # a family without a capability axis has none
    plain = {k: v for k, v in CAPABILITY_FAMILY.items() if k != "capability"}
    assert campaign_aggregate(plan_family(load_family(write_family(tmp_path, plain))), records,
                              command=["test"])["capability"] is None


def test_a_list_index_grid_key_as_the_axis(tmp_path, seed_key):
    """box: the height is terrain.size_m[2]; the depth, an ensemble key, is pooled."""
    fam = {"name": "capbox", "base": "box", "duration_s": 1.0,
           "grid": {"terrain.size_m[2]": [0.15, 0.1]}, "ensemble": {"terrain.size_m[0]": [0.3, 0.6]},
           "repeats": 2, "success": {"not_fallen": True, "forward_m_min": 5.2},
           "capability": {"axis": "terrain.size_m[2]", "label": "box height [m]"}}
    plan = plan_family(load_family(write_family(tmp_path, fam)))
    records = {r.run_id: {"run_id": r.run_id, "status": "ok",
                          "summary": {"fallen": False, "forward_m": 6.0 if r.cell["terrain.size_m[2]"] == 0.1
                                      or r.ensemble["terrain.size_m[0]"] == 0.3 else 4.0,
                                      "lateral_m": 0.0, "heading_change_deg": 0.0, "sim_time_s": 1.0,
                                      "wall_time_s": 1.0}} for r in plan.runs}
    cap = campaign_aggregate(plan, records, command=["test"])["capability"]
    assert [(p["x"], p["successes"], p["n"]) for p in cap["points"]] == [(0.1, 4, 4), (0.15, 2, 4)]
    assert cap["pooled"] == ["terrain.size_m[0]"]


def test_the_capability_figure_shows_each_point_with_its_wilson_bars_and_runs(tmp_path, seed_key):
    plan = plan_family(load_family(write_family(tmp_path, CAPABILITY_FAMILY)))
    _synthetic_results(plan, tmp_path / "runs.jsonl")
    agg = campaign_aggregate(plan, ResultsFile(tmp_path / "runs.jsonl").load(), command=["test"])
    fig = capability_figure(agg)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "step height [m]" and "step height" in ax.get_title()
    assert ax.get_legend().get_title().get_text() == "steps"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["3", "5"]
    assert len(ax.containers) == 2
    points = agg["capability"]["points"]
    for container, mine in zip(ax.containers, (points[:2], points[2:])):
        line, _, (segments,) = container.lines
        assert list(line.get_ydata()) == pytest.approx([p["success_rate"] for p in mine])
        assert list(line.get_xdata()) == pytest.approx([0.1, 0.2], abs=0.01)     # nudged apart
        ends = [v for seg in segments.get_segments() for v in (seg[0][1], seg[1][1])]
        assert ends == pytest.approx([v for p in mine for v in p["wilson95"]])
    assert [t.get_text() for t in ax.texts] == ["6/6", "4/8", "8/8", "2/8"]
    plt.close(fig)
    paths = write_outputs(agg, tmp_path / "out")
    assert matplotlib.image.imread(paths["capability_png"]).shape == (420, 640, 4)
    md = (tmp_path / "out" / "cells.md").read_text()
    assert "| step height [m] | steps | successes/runs | success rate | Wilson 95 % | cells pooled |" in md
    assert "| 0.2 | 5 | 2/8 | 25% | [0.07, 0.59] | 2 |" in md
    assert "| 0.1 | 3 | 6/6 (1 error) | 100% | [0.61, 1.00] | 2 |" in md
    plain = {k: v for k, v in CAPABILITY_FAMILY.items() if k != "capability"}
    agg = campaign_aggregate(plan_family(load_family(write_family(tmp_path, plain))), {}, command=["test"])
    assert "capability_png" not in write_outputs(agg, tmp_path / "plain")
    assert not (tmp_path / "plain" / "capability.png").exists()


def test_outputs_of_a_campaign(tmp_path, capsys, seed_key):
    family = write_family(tmp_path, {**TINY, "repeats": 2, "grid": {"gait.kp": [300.0, 400.0], "robot.segments": [3, 4]},
                                     "params": {}, "success": {"forward_m_min": 0.13}})
    out = tmp_path / "out"
    rc, err = run_cli(capsys, family, "--out", out, "--jobs", "1", "--quiet")
    assert rc == 0, err
    agg = json.loads((out / "cells.json").read_text())
    runs = lines(out / "runs.jsonl")
    assert agg["runs"] == {"planned": 8, "done": 8, "errors": 0, "missing": 0}
    for cell in agg["cells"]:
        mine = [r for r in runs if r["cell"] == cell["cell"]]
        forward = sorted(r["summary"]["forward_m"] for r in mine)
        assert cell["n"] == 2 and cell["successes"] == sum(f >= 0.13 for f in forward)
        assert cell["metrics"]["forward_m"]["median"] == pytest.approx(sum(forward) / 2)
        assert cell["wilson95"] == pytest.approx(list(wilson_interval(cell["successes"], 2)))
        assert all(r["success"] == (r["summary"]["forward_m"] >= 0.13) for r in mine)
        assert all(r["failed"] == ([] if r["success"] else ["forward_m_min"]) for r in mine)
    md = (out / "cells.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("| 300 |") or line.startswith("| 400 |")]
    assert len(rows) == 4
    first = agg["cells"][0]
    assert rows[0].startswith(f"| 300 | 3 | 2 | {first['successes']} | {first['successes'] / 2:.0%} |")
    data = figure_series(agg)
    assert data["x_key"] == "gait.kp" and sorted(data["series"]) == ["robot.segments=3", "robot.segments=4"]
    assert data["series"]["robot.segments=4"]["rate"] == [c["success_rate"] for c in agg["cells"]
                                                         if c["cell"]["robot.segments"] == 4]
    assert matplotlib.image.imread(out / "success.png").shape == (420, 640, 4)
    assert agg["machine"]["cores"] >= 1 and agg["cost"]["sim_s"] == pytest.approx(8 * 0.4)


def test_a_family_aggregated_without_running_counts_the_runs_not_there_as_missing(tmp_path):
    """run_family(run=False) (``fcp-report --results --no-run``) simulates nothing: every
    planned run not in the results file is missing, none is done."""
    from fcp_gait_ros.campaign.api import run_family
    out = tmp_path / "campaign"
    done = run_family(write_family(tmp_path, TINY), out, jobs=1, progress=False, run=False)
    assert done.aggregate["runs"] == {"planned": 6, "done": 0, "errors": 0, "missing": 6}
    assert not (out / "runs.jsonl").exists() or (out / "runs.jsonl").read_text() == ""
    assert all(c["n"] == 0 for c in done.aggregate["cells"])


# ------------------------------------------------------------------ ROS layouts (fcp-launch children)
# The launched run itself is tested in test_campaign_launch.py (a ROS test); here what
# needs no ROS: the plan's checks, the command line, the launcher's failures, the floors.

FAULTY = {**TINY, "grid": {"faults": [[], [{"t": 0.2, "fault": "kill", "node": "L2"}]]}, "repeats": 1}


@pytest.mark.parametrize("change, layout, key, message", [
    ({"record": True}, None, "record", "needs a ROS layout"),
    ({"compare_direct": True}, None, "compare_direct", "needs a ROS layout"),
    ({"success": {"rejoin_wall_s_max": 2.0}}, None, "success.rejoin_wall_s_max", "needs a ROS layout"),
    ({"layout": "processes", "success": {"equal_to_direct": True}}, None, "success.equal_to_direct",
     "needs compare_direct"),
    ({"layout": "processes", "success": {"bag_lost_s_max": 1.0}}, None, "success.bag_lost_s_max", "needs record"),
    ({"grid": {"faults": [[{"t": 0.2, "fault": "kill", "node": "recorder"}]]}}, "processes", "record",
     "kills the recorder"),
    ({}, "single-process", "layout", "needs layout processes"),
    ({"layout": "groups:2"}, None, "layout", "Input should be"),
    ({"base": "stairs", "grid": {"faults": [[]]}, "success": {"all_on_top": True, "end_when_met": True}},
     "processes", "success.end_when_met", "ends a run in the direct loop"),
])
def test_what_a_layout_cannot_do_is_an_error_of_the_family(tmp_path, seed_key, change, layout, key, message):
    with pytest.raises(FamilyError) as exc:
        plan_family(load_family(write_family(tmp_path, {**FAULTY, **change})), layout=layout)
    assert exc.value.key == key and message in str(exc.value)


def test_a_ros_layout_keeps_the_direct_run_ids_and_has_its_own(tmp_path, seed_key):
    fam = load_family(write_family(tmp_path, FAULTY))
    direct, processes = plan_family(fam), plan_family(fam, layout="processes", compare_direct=True)
    blob = {"scenario": direct.runs[0].scenario, "overrides": direct.runs[0].overrides, "ticks": 40}
    assert direct.runs[0].run_id == plan_mod.hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:16]
    assert processes.layout == "processes" and processes.compare_direct
    assert {r.run_id for r in direct.runs}.isdisjoint(r.run_id for r in processes.runs)
    assert all(r.as_dict()["layout"] == "processes" and r.compare_direct for r in processes.runs)
    with_bag = plan_family(load_family(write_family(tmp_path, {**FAULTY, "record": True})), layout="processes")
    assert {r.run_id for r in with_bag.runs}.isdisjoint(r.run_id for r in processes.runs)


@pytest.mark.parametrize("value", [1e-05, 1e20, 0.1, -0.0, 2.5e-300, 300, True, "forward", [1.5, 2], "1e-05", "yes"])
def test_a_parameter_reaches_the_launcher_as_it_was(value):
    from fcp_gait_ros.campaign.launcher import param_text
    from fcp_gait_ros.core.options import parse_param_overrides
    got = parse_param_overrides([param_text("gait.kp", value)])["gait.kp"]
    assert got == value and type(got) is type(value) and repr(got) == repr(value)


@pytest.mark.parametrize("extra, message", [
    (["--jobs", "2"], "--jobs: 2: layout processes runs one run at a time"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
])
def test_a_ros_layout_runs_one_run_at_a_time(tmp_path, capsys, seed_key, extra, message):
    family = write_family(tmp_path, FAULTY)
    rc, err = run_cli(capsys, family, "--layout", "processes", "--out", tmp_path / "out", *extra)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_failed_or_hung_launcher_is_an_error_with_its_last_lines(tmp_path, capsys, seed_key, monkeypatch):
    from fcp_gait_ros.campaign import launcher
    seen, real = [], launcher.launcher_argv

    def fake(spec, run_dir, scenario_file, domain_id, dt):
        seen.append((spec["layout"], domain_id, scenario_file.read_text(), real(spec, run_dir, scenario_file,
                                                                                domain_id, dt)))
        if spec["cell"]["faults"]:     # the kill cell hangs
            return [sys.executable, "-c", "import time; print('hanging', flush=True); time.sleep(600)"]
        return [sys.executable, "-c", "print('\\n'.join(f'line {i}' for i in range(50))); raise SystemExit(3)"]
    monkeypatch.setattr(launcher, "launcher_argv", fake)
    out = tmp_path / "out"
    rc, err = run_cli(capsys, write_family(tmp_path, FAULTY), "--layout", "processes", "--out", out, "--quiet",
                      "--run-timeout", "3")
    assert rc == 1 and "2 run(s) raised" in err
    records = {bool(r["cell"]["faults"]): r for r in lines(out / "runs.jsonl")}
    failed, hung = records[False], records[True]
    assert failed["status"] == hung["status"] == "error" and failed["layout"] == "processes"
    assert failed["error"] == "fcp-launch exited with exit code 3" and failed["exit_code"] == 3
    assert failed["output"].splitlines() == [f"line {i}" for i in range(20, 50)]
    assert hung["error"].startswith("fcp-launch did not finish within 3 s (stopped") and "hanging" in hung["output"]
    # what the real launcher would have been given: the scenario file, the seed and the overrides, a domain
    layout, domain, scenario, argv = seen[1]
    assert layout == "processes" and domain in range(101, 200) and "node: L2" in scenario
    assert argv[argv.index("--domain-id") + 1] == str(domain) and argv[argv.index("--duration") + 1] == "0.4"
    params = [argv[i + 1] for i, a in enumerate(argv) if a == "--param"]
    assert params == ["robot.segments:=3", f"{seed_key}:={hung['seed']}"]
    assert Path(argv[argv.index("--scenario") + 1]) == Path(hung["run_dir"]) / "scenario.yaml"


def test_criteria_and_metrics_of_fault_runs():
    from fcp_gait_ros.campaign.family import check_metric
    from fcp_gait_ros.campaign.stats import metric_value
    fam = parse_family({**TINY, "layout": "processes", "record": True, "compare_direct": True,
                        "success": {"equal_to_direct": True, "rejoin_wall_s_max": 2.0, "bag_lost_s_max": 1.0}})
    summary = {"fallen": False, "forward_m": 1.0, "lateral_m": 0.0, "heading_change_deg": 0.0,
               "faults": [{"node": "leg_L2", "fault": "kill", "wall_out_s": 1.5},
                          {"node": "leg_R3", "fault": "stop", "wall_out_s": 9.0},
                          {"node": "recorder", "fault": "kill"}],
               "recovered_bags": [{"lost_s": 0.4}]}
    assert failed_criteria(summary, fam.success, True) == []
    assert failed_criteria(summary, fam.success, None) == ["equal_to_direct"]
    slow = {**summary, "faults": [{"node": "leg_L2", "fault": "kill", "wall_out_s": 2.5}],
            "recovered_bags": [{"lost_s": 1.2}, {"error": "no chunk"}]}
    assert failed_criteria(slow, fam.success, False) == ["equal_to_direct", "rejoin_wall_s_max", "bag_lost_s_max"]
    never_back = {**summary, "faults": [{"node": "leg_L2", "fault": "kill"}]}
    assert failed_criteria(never_back, fam.success, True) == ["rejoin_wall_s_max"]
    assert check_metric("faults[0].wall_out_s") is None and check_metric("recovered_bags[1].lost_s") is None
    assert "wall_out_s" in check_metric("faults[0].wall_ot_s")
    assert metric_value(summary, "faults[0].wall_out_s") == 1.5 and metric_value(summary, "faults[5].wall_out_s") is None
    assert metric_value(summary, "recovered_bags[0].lost_s") == 0.4


def _record(cell_faults, seed=1, forward=12.0, fallen=False, equal=True, status="ok", **summary):
    rec = {"run_id": f"{json.dumps(cell_faults)}-{seed}", "cell": {"faults": cell_faults}, "seed": seed, "ticks": 3000,
           "layout": "processes", "status": status}
    if status == "ok":
        rec["summary"] = {"ticks": 3000, "fallen": fallen, "forward_m": forward, **summary}
        rec["equal_to_direct"] = equal
    else:
        rec["error"] = "fcp-launch exited with exit code 1"
    return rec


def test_the_floor_table_judges_each_floor_over_its_trials(tmp_path):
    from fcp_gait_ros.campaign import floors
    kill = lambda leg, t: [{"t": t, "fault": "kill", "node": leg}]              # noqa: E731
    leg_fault = lambda leg, s: [{"node": f"leg_{leg}", "fault": "kill", "wall_out_s": s}]   # noqa: E731
    records = [
        _record([], forward=12.0),
        _record(kill("L1", 4.0), forward=11.0, faults=leg_fault("L1", 1.2)),
        _record(kill("R5", 9.0), forward=10.0, faults=leg_fault("R5", 2.4)),        # 0.83 and 2.4 s: fails
        _record(kill("L9", 20.0), status="error"),                                 # not completed
        _record([{"t": 7.0, "fault": "stop", "node": "R3", "duration_s": 3.0}], forward=11.5, fallen=False),
        _record([{"t": 7.0, "fault": "kill", "node": "recorder"}],
                recovered_bags=[{"lost_s": 0.3, "messages": 9, "rosbags_messages": 9}]),
        _record([{"t": 5.0, "fault": "kill", "node": "L4", "respawn": False}]),     # lost for good: no floor here
    ]
    rows = {r["kind"]: r for r in floors.floor_rows(floors.trials(records))}
    assert rows["kill"]["trials"] == 3 and rows["kill"]["holds"] is False
    text = rows["kill"]["result"]
    assert "completed 2/3" in text and "not fallen 2/2 (1 not judged)" in text
    assert "forward >= 85% of the unfaulted run's 1/2 (1 not judged) (min 0.83)" in text
    assert "within 2 s wall 1/2 (1 not judged) (max 2.40 s)" in text
    assert "equal to the direct layout's 2/2 (1 not judged)" in text
    assert rows["stop"]["holds"] is True and rows["stop"]["trials"] == 1
    assert rows["recorder"]["holds"] is True and "<= 1 s of messages lost 1/1 (max 0.30 s)" in rows["recorder"]["result"]
    path = tmp_path / "runs.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records) + '{"run_id": "torn', )
    assert floors.main([str(tmp_path), "--markdown", str(tmp_path / "floors.md")]) == 0
    md = (tmp_path / "floors.md").read_text()
    assert "| kill -9 of one leg node (respawned, rejoins 0.5 s later) | 3 |" in md and "| **no** |" in md
    assert "| kill R5 at 9.0 s | 1 | processes | ok | False | 10.00 | 0.83 | 2.40 | – | True |" in md


def test_the_capability_curve_judges_a_run_as_its_cell_does(tmp_path, seed_key):
    """A run whose trajectory differs from the direct layout's fails equal_to_direct in its
    cell and in its capability point alike."""
    from fcp_gait_ros.campaign.stats import aggregate, capability
    fam = load_family(write_family(tmp_path, {**TINY, "layout": "processes", "compare_direct": True,
                                              "success": {"not_fallen": True, "equal_to_direct": True},
                                              "capability": {"axis": "gait.kp"}}))
    plan = plan_family(fam)
    summary = {"fallen": False, "forward_m": 1.0, "lateral_m": 0.0, "heading_change_deg": 0.0}
    records = {r.run_id: {"status": "ok", "summary": summary, "equal_to_direct": i % 2 == 0}
               for i, r in enumerate(plan.runs)}
    cells = aggregate(plan, records)
    points = capability(plan, records)["points"]
    assert [c["successes"] for c in cells] == [p["successes"] for p in points] == [2, 1]
    assert [c["n"] for c in cells] == [p["n"] for p in points] == [3, 3]
