"""re-run the recorded scenario with the recorded commands and compare the trajectories

    fcp-bag resim BAG.mcap [--layout direct] [--quiet] [--json FILE]

Everything comes from the bag (:class:`~fcp_gait_ros.bag.recorded.RecordedRun`: parameters,
scenario, tick count, the commands of ``/fcp/steering`` or the teleop input), nothing from
the files on disk; the run is ``sim.run.run_scenario`` in the direct layout, compared with
the recorded ``/fcp/trunk_poses`` (exact float64 equality), ``trajectory_sha256`` and
steering (docs/bags.md, "Re-simulation").  Prints ``EQUAL`` or ``DIFFERENT`` on stdout,
progress on stderr; exit code 0 equal, 1 different, 2 the bag cannot be re-simulated.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fcp_gait_ros.bag.errors import BagError
from fcp_gait_ros.bag.recorded import TRUNK_POSES, RecordedRun, ResimError
from fcp_gait_ros.bag.writer import git_revision
from fcp_gait_ros.sim.machine import environment_differences
from fcp_gait_ros.sim.progress import Progress

__all__ = ["add_arguments", "run", "resimulate"]

EXIT_EQUAL, EXIT_DIFFERENT = 0, 1        # (2: ResimError.exit_code)


def add_arguments(parser) -> None:
    parser.add_argument("bag", help="a bag recorded by fcp-launch --record")
    parser.add_argument("--layout", choices=("direct",), default="direct",
                        help="layout of the re-simulation (direct: no ROS, the reference)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="also write the comparison as JSON to FILE ('-': stdout)")


def _steering_tuple(s):
    return (int(s.command), int(s.allocation), float(s.propulsion_distance_left).hex(),
            float(s.propulsion_distance_right).hex(), int(s.sequence))


def resimulate(path, *, progress_stream=None, log=None) -> dict:
    """Re-simulate the bag at ``path``; returns the comparison (``equal`` and details).
    With ``progress_stream``, the run's progress line goes there."""
    log = log or (lambda text: None)
    run = RecordedRun.read(path)
    for w in run.warnings:
        log(f"warning: {w}")
    spec = run.spec()
    cfg, scenario = spec.cfg, spec.scenario
    sched = run.schedule(cfg)
    if sched.source == "none":
        raise ResimError(f"{path}: the bag holds no operator commands (no /fcp/steering, "
                         "/fcp/teleop or /cmd_vel messages); cannot re-simulate it")
    dt = cfg.sim.control_dt_s
    recorded_poses, result = run.trunk_poses, run.result
    ticks = spec.ticks
    if result.get("ticks") and result["ticks"] != ticks:
        log(f"the recorded run stopped after {result['ticks']} of {ticks} ticks: re-simulating {result['ticks']}")
        ticks = int(result["ticks"])
    recorded_hash = result.get("trajectory_sha256")
    if not recorded_poses and not recorded_hash:
        raise ResimError(f"{path}: nothing to compare with: the bag has no {TRUNK_POSES} and "
                         "no recorded trajectory_sha256")
    summary = (result.get("summary") or {})
    misses = summary.get("deadline_misses", (result.get("status") or {}).get("deadline_misses"))
    notes = list(sched.notes)
    if not recorded_hash:
        # no result record and no final status: a recording that ended early (a killed
        # recorder, a recovered file); re-simulate only as far as the bag goes
        last = max([*recorded_poses, *sched.steering, 0]) + 1
        if last < ticks:
            notes.append(f"the bag ends at tick {last - 1} of the run's {ticks} (recording "
                         f"interrupted?): re-simulated {last} ticks, compared up to there")
            ticks = last
    recorded_rev = spec.metadata.get("git_revision")
    if recorded_rev:
        current = git_revision()
        if recorded_rev != current or current.endswith("+dirty"):
            notes.append(f"recorded at git revision {recorded_rev}, re-simulated at {current}: a "
                         "change of the code (or uncommitted changes) can make the runs differ")
    if misses:
        notes.append(f"the recorded run had {misses} deadline miss(es): it is not deterministic, "
                     "a difference is expected")
    if summary.get("schedule_slips"):
        notes.append(f"the recorded run had {summary['schedule_slips']} teleop schedule slip(s)")
    log(f"re-simulating '{scenario.name}' ({scenario.terrain.type} terrain, scenario from "
        f"{spec.scenario_source}), {ticks} ticks ({ticks * dt:.2f} s sim), parameters from the "
        f"bag, commands from {sched.source}: {sched.words()}")

    from fcp_gait_ros.sim.run import run_scenario  # imports pybullet: only when re-simulating
    wanted = {k for k in recorded_poses if 0 <= k < ticks}
    got: dict[int, np.ndarray] = {}
    steering: dict = {}

    def spy(run, loop):
        def observe(k, states, commands):
            if k in wanted:
                got[k] = np.array(run.sim.trunk_poses(), dtype=np.float64, copy=True)
        loop.observers.append(observe)
        operator_steering = loop.operator.steering

        def steering_spy(tick):
            s = operator_steering(tick)
            steering[tick] = s
            return s
        loop.operator.steering = steering_spy
    progress = None if progress_stream is None else Progress(ticks * dt, label="resim", stream=progress_stream)
    resim = run_scenario(cfg, scenario, ticks=ticks, schedule=sched.schedule, keep_history=False,
                         hooks=[spy], progress=progress)
    wall, resim_summary = resim.wall_time_s, resim.summary

    # trunk poses, tick by tick (another shape: an infinite deviation)
    differing = [k for k in sorted(wanted) if recorded_poses[k].shape != got[k].shape
                 or not np.array_equal(recorded_poses[k], got[k])]
    first, max_pos, max_quat = (differing or [None])[0], 0.0, 0.0
    for k in differing:
        d = np.abs(recorded_poses[k] - got[k]) if recorded_poses[k].shape == got[k].shape else np.full((1, 7), np.inf)
        max_pos, max_quat = max(max_pos, float(np.nanmax(d[:, :3]))), max(max_quat, float(np.nanmax(d[:, 3:])))
    # steering, tick by tick
    steer_diff = [k for k in sorted(sched.steering)
                  if k < ticks and (k not in steering or
                                    _steering_tuple(steering[k]) != _steering_tuple(sched.steering[k]))]
    hash_equal = None if not recorded_hash else recorded_hash == resim_summary["trajectory_sha256"]
    equal = not differing and hash_equal is not False
    machine = {}
    if not equal and spec.metadata.get("trajectory_environment"):
        try:
            machine = environment_differences(json.loads(spec.metadata["trajectory_environment"]))
        except (ValueError, AttributeError):
            notes.append("the bag's trajectory_environment metadata is not readable JSON")
    return {
        "bag": str(path), "equal": equal, "scenario": scenario.name,
        "terrain": scenario.terrain.type, "ticks": ticks, "layout": "direct",
        "commands": sched.words(), "commands_source": sched.source,
        "pose_samples": len(wanted), "pose_samples_differing": len(differing), "first_differing_tick": first,
        "first_differing_time_s": None if first is None else round(first * dt, 6),
        "max_position_deviation_m": max_pos, "max_orientation_deviation": max_quat,
        "trajectory_sha256": resim_summary["trajectory_sha256"], "recorded_trajectory_sha256": recorded_hash,
        "trajectory_sha256_source": result.get("source") if recorded_hash else None,
        "trajectory_sha256_equal": hash_equal, "steering_ticks_compared": len([k for k in sched.steering if k < ticks]),
        "steering_ticks_differing": len(steer_diff), "first_steering_difference": steer_diff[0] if steer_diff else None,
        "wall_time_s": round(wall, 3), "notes": notes, "machine_differences": {k: list(v) for k, v in machine.items()},
        "resim_summary": {k: resim_summary[k] for k in ("forward_m", "lateral_m", "heading_change_deg", "fallen")},
    }


def _format(r: dict) -> list[str]:
    n, h = r["pose_samples"], r["recorded_trajectory_sha256"]
    compared = [f"{n} trunk-pose samples of /fcp/trunk_poses"] * bool(n) + \
        [f"trajectory_sha256 (recorded in {r['trajectory_sha256_source']})"] * bool(h) + \
        [f"the steering of {r['steering_ticks_compared']} ticks"] * bool(r["steering_ticks_compared"])
    lines = [f"resim: '{r['scenario']}' ({r['terrain']}), {r['ticks']} ticks in the direct layout "
             f"({r['wall_time_s']:.1f} s wall); commands from {r['commands_source']}: {r['commands']}",
             "compared: " + ", ".join(compared), *(f"note: {note}" for note in r["notes"])]
    if r["steering_ticks_differing"]:
        lines.append(f"steering: {r['steering_ticks_differing']} tick(s) differ from the recorded /fcp/steering, the "
                     f"first at tick {r['first_steering_difference']} (the recorded commands were not reproduced)")
    if r["equal"]:
        parts = [f"all {n} recorded trunk-pose samples are bit-identical"] * bool(n) + \
            [f"trajectory_sha256 {r['trajectory_sha256'][:16]}... matches"] * bool(h)
        return lines + ["EQUAL: " + "; ".join(parts)]
    parts = []
    if r["pose_samples_differing"]:
        parts.append(f"trunk poses first differ at tick {r['first_differing_tick']} (t={r['first_differing_time_s']:.2f} "
                     f"s), {r['pose_samples_differing']} of {n} samples differ; max deviation "
                     f"{r['max_position_deviation_m']:.3g} m (position), {r['max_orientation_deviation']:.3g} (quaternion)")
    elif n:
        parts.append(f"all {n} trunk-pose samples equal")
    if r["trajectory_sha256_equal"] is False:
        parts.append(f"trajectory_sha256 {r['trajectory_sha256'][:16]}... != recorded {h[:16]}...")
    machine = r.get("machine_differences") or {}
    if machine:
        parts.append("recorded on another machine or environment: " + ", ".join(
            f"{k} {a!r} there, {b!r} here" for k, (a, b) in machine.items()) + " (docs/determinism.md)")
    return lines + [("DIFFERENT (machine): " if machine else "DIFFERENT: ") + "; ".join(parts)]


def run(args) -> int:
    err = sys.stderr

    def log(text):
        if not args.quiet:
            print(f"fcp-bag resim: {text}", file=err, flush=True)
    try:
        result = resimulate(args.bag, progress_stream=None if args.quiet else err, log=log)
    except BagError as exc:             # unreadable bag: not "DIFFERENT" (exit 1)
        raise exc if isinstance(exc, ResimError) else ResimError(str(exc)) from None
    for line in _format(result):
        print(line, flush=True)
    if args.json:
        text = json.dumps(result, indent=2, default=str) + "\n"
        if args.json == "-":
            sys.stdout.write(text)
        else:
            Path(args.json).write_text(text)
    return EXIT_EQUAL if result["equal"] else EXIT_DIFFERENT
