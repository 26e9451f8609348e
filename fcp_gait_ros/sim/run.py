"""A simulated run of a scenario: the PyBullet world, its metrics and its summary.

Shared by the ``direct`` layout (fcp_gait_ros.core.lockstep.DirectLoop calls it as its
plant) and the ROS simulator node, so that every layout measures the same way.
Imports pybullet (through fcp_gait_ros.sim), never rclpy.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from fcp_gait_ros.core.faults import FaultPlan
from fcp_gait_ros.core.lockstep import DirectLoop, TickObserver, schedule_ticks
from fcp_gait_ros.core.messages import Command, LegCommand, LegState
from fcp_gait_ros.core.metrics import RunMetrics
from fcp_gait_ros.core.operator_logic import Operator, Rejected
from fcp_gait_ros.core.options import ticks_for
from fcp_gait_ros.core.scenario import Scenario, StairsTerrain
from fcp_gait_ros.sim.animation import AnimationObserver, write_frames
from fcp_gait_ros.sim.camera import SnapshotObserver, snapshot_ticks
from fcp_gait_ros.sim.falls import FALL_CONTACT_S, contact_spread, lies, upside_down
from fcp_gait_ros.sim.physics import Simulation
from fcp_gait_ros.sim.progress import Progress
from fcp_gait_ros.sim.terrain import goal_x, height_at

__all__ = ["SimulationRun", "RunResult", "run_scenario", "scenario_loop", "scenario_schedule", "write_run_outputs",
           "FALL_CHECK_PERIOD_TICKS", "DEADLOCK_S"]

#: How often the run checks for a fall (trunk on the ground or upside down) [ticks].
FALL_CHECK_PERIOD_TICKS = 10
#: A leg in one mode for this long counts as a deadlock [s].
DEADLOCK_S = 20.0


class SimulationRun:
    """The simulator side of a run: steps PyBullet and measures what the robot does.

    ``leg_states()`` gives the states of the current tick; ``advance(commands)`` records
    the commands' modes with the world state of that tick, applies them and steps one
    control period.  ``summary()`` is the run summary (``summary.json``).
    """

    def __init__(self, cfg, scenario: Scenario, gui: bool = False, keep_history: bool = True,
                 snapshot_times_s: Sequence[float] | None = None, run_ticks: int | None = None,
                 animation_fps: float | None = None):
        self.cfg, self.scenario = cfg, scenario
        self.sim = Simulation(cfg, scenario, gui=gui)
        dt = cfg.sim.control_dt_s
        self.snapshots = None                        # renders the world at chosen ticks
        if snapshot_times_s:
            last = run_ticks if run_ticks is not None else ticks_for(scenario.duration_s, dt)
            self.snapshots = SnapshotObserver(self.sim, snapshot_ticks(snapshot_times_s, dt, last), dt,
                                              terrain=scenario.terrain)
        # frames of a moving picture, every 1/animation_fps s of sim time (sim/animation.py)
        self.animation = AnimationObserver(self.sim, animation_fps, dt) if animation_fps else None
        self.metrics = RunMetrics(cfg.robot.segments, dt, cfg.gait.relay_offset_radius_m,
                                  deadlock_ticks=int(DEADLOCK_S / dt),
                                  phases=[(c.t, c.label) for c in scenario.commands],
                                  reference=reference_plan(cfg, scenario))
        self.keep_history = keep_history
        self.trunk_xy: list[np.ndarray] = []
        self.fallen_reason: str | None = None
        self.ik_clamped_commands = 0
        self.trunk_contact_ticks = 0                 # ticks with any trunk on the terrain
        self.trunk_leaning_ticks = 0                 # ticks with a trunk touching, not lying
        self._contact_run: dict[str, int] = {}       # trunk -> consecutive checks in contact
        self.most_on_top = 0                         # stairs: most trunks on the top tread at once
        self.all_on_top_at_s: float | None = None # stairs: sim time all N first were
        self.goal_x = goal_x(scenario.terrain)       # box, descending stairs: the line to cross
        self.most_past = 0                           # most trunks beyond goal_x at once
        self.all_past_at_s: float | None = None      # sim time all N first were

    @property
    def tick(self) -> int:
        return self.sim.tick

    def leg_states(self, tick: int | None = None) -> list[LegState]:
        if tick is not None and tick != self.sim.tick:
            raise ValueError(f"leg states asked for tick {tick}, simulation is at tick {self.sim.tick}")
        return self.sim.leg_states()

    def advance(self, commands: Sequence[LegCommand]) -> None:
        """Record tick k (modes of ``commands``, world state), apply them, step to k+1."""
        sim = self.sim
        poses, tips = sim.observed()        # as leg_states() read them at this state
        self.metrics.on_tick(sim.tick, [c.mode for c in commands], poses, tips)
        self.ik_clamped_commands += sum(1 for c in commands if c.ik_clamped)
        if self.keep_history:
            self.trunk_xy.append(poses[:, :3].copy())
        if self.snapshots is not None:
            self.snapshots(sim.tick, None, commands)
        if self.animation is not None:
            self.animation(sim.tick, None, commands)
        if sim.tick % FALL_CHECK_PERIOD_TICKS == 0:
            self._track_goals(poses)
            if self.fallen_reason is None:
                self._check_fall(poses)
        sim.apply_commands(commands)
        sim.step_tick()

    # The Plant protocol of fcp_gait_ros.core.lockstep, for the direct layout.
    def apply_commands(self, commands: Sequence[LegCommand]) -> None:
        self._pending = commands

    def step_tick(self) -> None:
        self.advance(self._pending)

    def _check_fall(self, poses: np.ndarray) -> None:
        """Fallen: a non-finite state, a trunk upside down, or a trunk lying on the
        terrain for FALL_CONTACT_S without a break (:mod:`fcp_gait_ros.sim.falls`); a trunk
        that touches it and does not lie leans, and is counted in ``trunk_leaning_s``.
        ``poses``: the trunk poses of this state (:meth:`advance` has read them)."""
        sim = self.sim
        if not sim.is_finite():
            self.fallen_reason = f"non-finite state at t={sim.time_s:.2f} s"
            return
        rolled = upside_down(poses)
        if rolled:
            self.fallen_reason = f"trunk {rolled[0]} upside down at t={sim.time_s:.2f} s"
            return
        touching = {name: points for name, points in sim.body_ground_contact_points().items()
                    if name.startswith("trunk")}
        if touching:
            self.trunk_contact_ticks += FALL_CHECK_PERIOD_TICKS
        lying = {t for t, points in touching.items()
                 if lies(contact_spread(poses[int(t.split("_")[1]) - 1], points), self.cfg.robot.trunk.depth_m)}
        if len(lying) < len(touching):
            self.trunk_leaning_ticks += FALL_CHECK_PERIOD_TICKS
        self._contact_run = {t: self._contact_run.get(t, 0) + 1 for t in lying}
        limit = FALL_CONTACT_S / (FALL_CHECK_PERIOD_TICKS * self.cfg.sim.control_dt_s)
        for trunk, checks in sorted(self._contact_run.items()):
            if checks > limit:
                self.fallen_reason = (f"{trunk} lay on the ground for {FALL_CONTACT_S} s "
                                      f"(t={sim.time_s:.2f} s)")
                return

    def segments_on_top(self, poses=None) -> int | None:
        """Ascending stairs: trunks whose centre is over the top tread and above it (now, or
        in the (N, >= 3) trunk ``poses`` given); else None."""
        terrain = self.scenario.terrain
        if not isinstance(terrain, StairsTerrain) or terrain.descending:
            return None
        top = terrain.steps * terrain.rise_m
        count = 0
        for x, y, z in (self.sim.trunk_poses() if poses is None else poses)[:, :3]:
            if height_at(terrain, x, y) >= top - 1e-9 and z > top:
                count += 1
        return count

    def _track_goals(self, poses) -> None:
        """The most trunks on the top tread at once, and when all N first were (ascending
        stairs: the floor is "all N trunks above the top tread within 120 s"; the most on top
        at once is reported, since a body may walk off a finite top again); the same for the
        trunks beyond the goal line of a box or a descending staircase."""
        n = self.cfg.robot.segments
        count = self.segments_on_top(poses)
        if count is not None:
            self.most_on_top = max(self.most_on_top, count)
            if count == n and self.all_on_top_at_s is None:
                self.all_on_top_at_s = round(self.sim.time_s, 3)
        past = self.segments_past(poses)
        if past is not None:
            self.most_past = max(self.most_past, past)
            if past == n and self.all_past_at_s is None:
                self.all_past_at_s = round(self.sim.time_s, 3)

    def segments_past(self, poses=None) -> int | None:
        """Box, descending stairs: trunks whose centre is beyond the goal line (the box's
        far face, the last riser), now or in ``poses``; else None."""
        if self.goal_x is None:
            return None
        xs = (self.sim.trunk_poses() if poses is None else poses)[:, 0]
        return int(sum(1 for x in xs if x > self.goal_x))

    def summary(self, layout: str, wall_time_s: float, deadline_misses: int = 0) -> dict:
        m = self.metrics.summary()
        on_top_end = self.segments_on_top()          # None: not an ascending staircase
        sim_time = m["sim_time_s"]
        return {
            "scenario": self.scenario.name, "layout": layout,
            "segments": self.cfg.robot.segments,
            "perturb_seed": self.cfg.sim.perturbation.seed,
            "sim_time_s": sim_time, "wall_time_s": round(wall_time_s, 3),
            "rtf": round(sim_time / wall_time_s, 3) if wall_time_s > 0 else None,
            "forward_m": m["forward_m"], "lateral_m": m["lateral_m"],
            "heading_change_deg": m["heading_change_deg"],
            "fallen": self.fallen_reason is not None, "fallen_reason": self.fallen_reason,
            "trunk_contact_s": round(self.trunk_contact_ticks * self.cfg.sim.control_dt_s, 2),
            "trunk_leaning_s": round(self.trunk_leaning_ticks * self.cfg.sim.control_dt_s, 2),
            "segments_on_top": self.most_on_top if on_top_end is not None else None,
            "segments_on_top_end": on_top_end,
            "all_on_top_at_s": self.all_on_top_at_s,
            "segments_past": self.most_past if self.goal_x is not None else None,
            "all_past_at_s": self.all_past_at_s,
            "relay_error_m": {k: m["relay_error_m"][k] for k in ("median", "p95", "max", "count")},
            "coupled_swing_violations": m["coupled_swing_violations"],
            "pair_swing_ticks": m["pair_swing_ticks"],
            "adjacent_swing_ticks": m["adjacent_swing_ticks"],
            "deadline_misses": deadline_misses,
            "steps_per_leg": m["steps_per_leg"],
            "deadlock": m["deadlock"],
            "ik_clamped_commands": self.ik_clamped_commands,
            "phases": m["phases"],
            "trajectory_sha256": m["trajectory_sha256"],
        }

    def write_history(self, path: Path) -> None:
        """Per-tick data for the figures: modes (ticks x 2N), trunk positions, landings."""
        metrics = self.metrics
        np.savez_compressed(
            path,
            control_dt_s=self.cfg.sim.control_dt_s,
            modes=np.array(metrics.mode_history, dtype=np.int8),
            trunk_xyz=np.array(self.trunk_xy, dtype=np.float32),
            landings=json.dumps(metrics.landings),
            phases=json.dumps([p.as_dict() for p in metrics.phases]),
            heading_rad=np.array(metrics.heading_history, dtype=np.float64),
            heading_ref_rad=np.array(metrics.reference_history, dtype=np.float64))

    def write_snapshots(self, path: Path) -> bool:
        """The frames rendered during the run (``snapshot_times_s``), if any, as an .npz
        of ``times_s`` and ``images``, which ``fcp-report RUN_DIR`` composes into
        snapshots.png without re-running the scenario; False when there are none."""
        frames = self.snapshots.frames if self.snapshots is not None else []
        if not frames:
            return False
        np.savez_compressed(path, times_s=np.array([t for t, _ in frames]),
                            images=np.stack([img for _, img in frames]))
        return True

    def write_animation(self, path: Path) -> bool:
        """The frames of the moving picture (``animation_fps``), if any, as an .npz that
        ``fcp-report RUN_DIR --animation`` encodes (sim/animation.py); False when there are none."""
        return self.animation is not None and write_frames(path, self.animation)

    def close(self) -> None:
        self.sim.close()


def reference_plan(cfg, scenario: Scenario) -> list[tuple[float, bool, float, float]]:
    """(t, psi* latched, turn rate, speed) of each schedule entry, from a twin of the
    operator (what RunMetrics needs to reproduce the first legs' psi*)."""
    twin = Operator(cfg)
    plan = []
    for c in scenario.commands:
        try:
            changed = twin.apply(c.value)
        except Rejected:
            changed = False
        plan.append((c.t, changed, twin.rate, twin.speed))
    return plan


def scenario_schedule(scenario: Scenario, control_dt_s: float) -> list[tuple[int, Command]]:
    """The scenario's teleop commands as (tick, command), in order."""
    return schedule_ticks([(c.t, c.value) for c in scenario.commands], control_dt_s)


class StopFlag(Protocol):
    stopped: bool


#: Called once with the run and its loop before the first tick: where a caller adds
#: tick observers, wraps a controller for timing or spies on the operator.  It may
#: return a callable, which is called once the last tick has run.
RunHook = Callable[[SimulationRun, DirectLoop], Callable[[], None] | None]


@dataclass
class RunResult:
    """What :func:`run_scenario` returns.  ``run`` is closed (no PyBullet state), but its
    metrics, history and rendered frames stay readable."""
    summary: dict
    run: SimulationRun
    loop: DirectLoop
    wall_time_s: float
    interrupted: bool = False
    frames: list = field(default_factory=list)


@contextmanager
def scenario_loop(cfg, scenario: Scenario, *, schedule: Sequence[tuple[int, Command]] | None = None,
                  observers: Sequence[TickObserver] = (), gui: bool = False, keep_history: bool = True,
                  snapshot_times: Sequence[float] | None = None, run_ticks: int | None = None,
                  animation_fps: float | None = None,
                  plan: FaultPlan | None = None) -> Iterator[tuple[SimulationRun, DirectLoop]]:
    """The (run, loop) pair :func:`run_scenario` steps, for a caller that must step it
    tick by tick itself (the benchmark's profile); closed on exit.  ``plan``: the faults
    to inject (default: the scenario's fault entries)."""
    dt = cfg.sim.control_dt_s
    schedule = scenario_schedule(scenario, dt) if schedule is None else list(schedule)
    plan = FaultPlan.from_scenario(cfg, scenario) if plan is None else plan
    run = SimulationRun(cfg, scenario, gui=gui, keep_history=keep_history,
                        snapshot_times_s=snapshot_times, run_ticks=run_ticks, animation_fps=animation_fps)
    try:
        yield run, DirectLoop(cfg, run, schedule, observers=list(observers), plan=plan)
    finally:
        run.close()


def run_scenario(cfg, scenario: Scenario, *, ticks: int | None = None,
                 schedule: Sequence[tuple[int, Command]] | None = None,
                 observers: Sequence[TickObserver] = (), hooks: Sequence[RunHook] = (),
                 progress: Progress | None = None, stop: StopFlag | None = None,
                 realtime: bool = False, gui: bool = False, keep_history: bool = True,
                 snapshot_times: Sequence[float] | None = None, layout: str = "direct",
                 run_dir: Path | None = None, summary_path: Path | None = None,
                 animation_fps: float | None = None, plan: FaultPlan | None = None,
                 until: Callable[[SimulationRun], bool] | None = None) -> RunResult:
    """Run ``scenario`` in one process: the 2N controllers and the operator called directly
    (:class:`~fcp_gait_ros.core.lockstep.DirectLoop`, the tick semantics of every layout)
    on a :class:`SimulationRun`.  The one way to run a scenario without ROS: the launcher's
    direct layout, resim, the report, the benchmark profile, the campaigns and the tests
    all call it.

    ``ticks``: control ticks to run (default: the scenario's duration); ``schedule``:
    (tick, command) pairs (default: the scenario's commands); ``observers``: called as
    ``observer(tick, states, commands)`` every tick; ``hooks``: called once as
    ``hook(run, loop)`` before the first tick (see RunHook); ``progress``: updated every 10 ticks;
    ``stop``: an object whose ``stopped`` ends the run early (``interrupted``);
    ``realtime``: never faster than the wall clock; ``animation_fps``: render frames of a
    moving picture at this rate of sim time (``run.animation``); ``plan``: the faults to
    inject (default: the scenario's fault entries; core/faults.py), reported in the
    summary's ``faults``; ``until``: a predicate of the run, asked after every tick, that
    ends the run early when true (a campaign's terrain criterion once met; the summary's
    ``ended_early_at_s``).  With ``run_dir`` / ``summary_path`` the summary (and history,
    snapshots, animation) are written there.
    """
    dt = cfg.sim.control_dt_s
    ticks = ticks_for(scenario.duration_s, dt) if ticks is None else int(ticks)
    with scenario_loop(cfg, scenario, schedule=schedule, observers=observers, gui=gui,
                       keep_history=keep_history, snapshot_times=snapshot_times, run_ticks=ticks,
                       animation_fps=animation_fps, plan=plan) as (run, loop):
        finishers = [f for f in (hook(run, loop) for hook in hooks) if f is not None]
        x0 = float(run.sim.trunk_poses()[0, 0])
        if progress is not None:
            progress.restart()
        interrupted = ended_early = False
        start = time.perf_counter()
        for _ in range(ticks):
            if stop is not None and stop.stopped:
                interrupted = True
                break
            loop.step()
            k = loop.tick
            if realtime:
                delay = start + k * dt - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if progress is not None and k % 10 == 0:
                progress.update(k * dt, float(run.sim.trunk_poses()[0, 0]) - x0)
            if until is not None and until(run):
                ended_early = True
                break
        wall = time.perf_counter() - start
        for finish in finishers:
            finish()
        summary = run.summary(layout, wall, 0)
        summary["ticks"] = run.tick
        summary["faults"] = loop.faults.summary(run.tick)
        summary["lockstep_messages"] = loop.lockstep_messages()
        summary["rejected_messages"] = {}          # no messages in one process: nothing to refuse
        if interrupted:
            summary["interrupted"] = True
        if ended_early:
            summary["ended_early_at_s"] = round(run.tick * dt, 3)
        if progress is not None:
            progress.update(run.tick * dt, float(run.sim.trunk_poses()[0, 0]) - x0, force=True)
        if run_dir is not None or summary_path is not None:
            write_run_outputs(run, summary, run_dir, summary_path)
        frames = run.snapshots.frames if run.snapshots is not None else []
    return RunResult(summary, run, loop, wall, interrupted, frames)


def write_run_outputs(run, summary: dict, run_dir: Path | None, summary_path: Path | None = None) -> None:
    """summary.json and history.npz (and the rendered snapshots and animation frames, if
    any) into the run folder; the summary also to ``summary_path``."""
    text = json.dumps(summary, indent=2) + "\n"
    if run_dir is not None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "summary.json").write_text(text)
        run.write_history(run_dir / "history.npz")
        run.write_snapshots(run_dir / "snapshots.npz")
        run.write_animation(run_dir / "animation.npz")
    if summary_path is not None:
        summary_path = Path(summary_path)
        summary_path.parent.mkdir(parents=True, exist_ok=True)
        summary_path.write_text(text)
