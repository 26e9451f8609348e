"""Runs are reproducible: on one machine, under every CPU-chosen kernel, and against a
committed reference.

* The same perturbation seed gives the same run; seed 0 is the nominal start; seeds differ.
* The trajectory does not depend on OpenBLAS's CPU-chosen kernels nor on numpy's
  CPU-dispatched SIMD loops: a short run in a fresh interpreter under each
  ``OPENBLAS_CORETYPE`` this CPU can execute, and with numpy's AVX-512 loops disabled,
  gives one ``trajectory_sha256`` (before fcp_gait_ros/core/linalg.py the kernels chose
  three different ones on one Intel Xeon).
* The three runs of test/reference_runs.py give the hashes of test/reference_shas.json.
  A machine whose environment differs from the reference's (interpreter, wheels, or a CPU
  without the recorded flags, or another CPU model) skips with a message naming the
  difference when its hashes differ -- never a failure for the CPU alone; on the
  reference's CPU model a difference fails: the code changed the trajectories.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pybullet")

import reference_runs  # noqa: E402  (test/ is on sys.path under pytest)

from fcp_gait_ros.core.config import load_config  # noqa: E402
from fcp_gait_ros.core.scenario import load_scenario  # noqa: E402
from fcp_gait_ros.sim.machine import cpu_model_and_flags, environment_differences  # noqa: E402
from fcp_gait_ros.sim.physics import initial_start  # noqa: E402
from fcp_gait_ros.sim.run import run_scenario  # noqa: E402

HERE = Path(__file__).resolve().parent
PROBE = ("import sys; sys.path.insert(0, {here!r}); import reference_runs; "
         "print(reference_runs.run_sha('turn'))")


def _sha(seed: int, seconds: float = 1.0) -> tuple[str, dict]:
    cfg = load_config(overrides={"sim.perturbation.seed": seed})
    s = run_scenario(cfg, load_scenario("flat"), ticks=int(seconds / cfg.sim.control_dt_s),
                     keep_history=False).summary
    return s["trajectory_sha256"], s


def test_a_perturbation_seed_reproduces_its_run_and_seeds_differ():
    a, summary = _sha(5)
    b, _ = _sha(5)
    c, _ = _sha(6)
    nominal, nominal_summary = _sha(0)
    assert a == b
    assert len({a, c, nominal}) == 3
    assert summary["perturb_seed"] == 5 and nominal_summary["perturb_seed"] == 0


def test_the_perturbation_is_small_and_seed_zero_is_none():
    p = load_config().sim.perturbation
    none = initial_start(p.__class__(0, p.position_m, p.yaw_rad, p.joint_rad), 60)
    assert (none.dx, none.dy, none.yaw) == (0.0, 0.0, 0.0) and set(none.joint_offsets) == {0.0}
    for seed in range(1, 20):
        s = initial_start(p.__class__(seed, p.position_m, p.yaw_rad, p.joint_rad), 60)
        assert max(abs(s.dx), abs(s.dy)) <= p.position_m and abs(s.yaw) <= p.yaw_rad
        assert len(s.joint_offsets) == 60 and max(map(abs, s.joint_offsets)) <= p.joint_rad
        assert s.dx != 0.0 and s.yaw != 0.0


def _core_types() -> list[str]:
    """OpenBLAS core types this CPU can execute (Prescott: SSE3, any x86-64)."""
    flags = cpu_model_and_flags()[1]
    types = ["Prescott"]
    if {"avx2", "fma"} <= flags:
        types += ["Haswell", "Zen"]
    if {"avx512f", "avx512vl", "avx512bw", "avx512dq"} <= flags:
        types.append("SkylakeX")
    return types


def test_no_cpu_chosen_kernel_changes_the_trajectory():
    if not sys.platform.startswith("linux") or os.uname().machine != "x86_64":
        pytest.skip("the kernels compared are x86-64 ones")
    envs = {f"OPENBLAS_CORETYPE={t}": {"OPENBLAS_CORETYPE": t} for t in _core_types()}
    envs["numpy without AVX-512"] = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    envs["as found"] = {}
    shas = {}
    for label, extra in envs.items():
        env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
        env.update(extra)
        proc = subprocess.run([sys.executable, "-c", PROBE.format(here=str(HERE))], env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        shas[label] = proc.stdout.strip().splitlines()[-1]
    assert len(set(shas.values())) == 1, shas


def test_reference_runs_give_the_committed_hashes():
    reference = json.loads(reference_runs.REFERENCE.read_text())
    assert reference["duration_s"] == reference_runs.DURATION_S
    assert set(reference["trajectory_sha256"]) == set(reference_runs.RUNS)
    shas = {name: reference_runs.run_sha(name) for name in reference_runs.RUNS}
    if shas == reference["trajectory_sha256"]:
        return
    different = environment_differences(reference["made_with"])
    if different:
        pytest.skip("trajectories differ from test/reference_shas.json on this machine, whose "
                    "environment differs from the reference's: "
                    + "; ".join(f"{k}: reference {a!r}, here {b!r}" for k, (a, b) in different.items())
                    + " (a machine dependence: report it)")
    changed = [n for n in shas if shas[n] != reference["trajectory_sha256"][n]]
    pytest.fail(f"the runs {changed} changed their trajectory on the reference's machine and "
                "environment; if the change is intended, regenerate the file with "
                "`.venv/bin/python test/reference_runs.py --write` and say why in the commit")
