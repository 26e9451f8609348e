"""``--layout direct``: the simulator and the 2N controllers in this process, no ROS.

fcp_gait_ros.lockstep.DirectLoop with SimulationRun as its plant: exactly the tick
semantics of the ROS graph (a leg sees its neighbours' outputs of the previous tick and
the steering for the current one), so its ``trajectory_sha256`` equals the ROS
layouts'.  No rclpy is imported.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

from fcp_gait_ros.lockstep import DirectLoop, schedule_ticks

__all__ = ["run_direct"]


def run_direct(cfg, scenario, ticks: int, *, run_dir: Optional[Path], summary_path: Optional[Path] = None,
               progress: bool = True, realtime: bool = False, gui: bool = False,
               stop=None, stream=None, tick_times: Optional[Path] = None,
               snapshot_times: Optional[list] = None) -> dict:
    """Run ``ticks`` control ticks; write summary.json/history.npz; return the summary."""
    from fcp_gait_ros.runner import Progress, SimulationRun
    from fcp_gait_ros.launch.options import write_run_outputs
    dt = cfg.sim.control_dt_s
    run = SimulationRun(cfg, scenario, gui=gui, snapshot_times_s=snapshot_times, run_ticks=ticks)
    try:
        schedule = schedule_ticks([(c.t, c.value) for c in scenario.commands], dt)
        loop = DirectLoop(cfg, run, schedule, observers=[])
        tt = None
        if tick_times is not None:
            tt = _instrument(loop, run, ticks, tick_times)
        bar = None
        if progress:
            bar = Progress(ticks * dt) if stream is None else Progress(ticks * dt, stream=stream)
            if stream is not None and not (hasattr(stream, "isatty") and stream.isatty()):
                bar.period_s = 10.0
        x0 = float(run.sim.trunk_poses()[0, 0])
        start = time.perf_counter()
        if tt is not None:
            tt.loop_start_ns = time.perf_counter_ns()
        interrupted = False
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
            if bar is not None and k % 10 == 0:
                bar.update(k * dt, float(run.sim.trunk_poses()[0, 0]) - x0)
        wall = time.perf_counter() - start
        if tt is not None:
            tt.loop_end_ns = time.perf_counter_ns()
            tt.write(run.tick)
        summary = run.summary("direct", wall, 0)
        summary["ticks"] = run.tick
        if interrupted:
            summary["interrupted"] = True
        if bar is not None:
            bar.update(run.tick * dt, float(run.sim.trunk_poses()[0, 0]) - x0, force=True)
        write_run_outputs(run, summary, run_dir, summary_path)
        return summary
    finally:
        run.close()


def _instrument(loop, run, ticks: int, path: Path):
    """Benchmark stamps of the direct layout: "published" when the tick's states are
    read, "received" when each controller's command exists (fcp_gait_ros.bench)."""
    from fcp_gait_ros.bench.ticktimes import TickTimes
    tt = TickTimes(ticks, len(loop.controllers), path, "direct")
    now = tt.now
    read_states = run.leg_states

    def leg_states(tick=None):
        states = read_states(tick)
        tt.published[run.tick, :] = now()
        return states
    run.leg_states = leg_states
    for j, controller in enumerate(loop.controllers):
        def timed(state, inputs, _step=controller.step, _j=j):
            out = _step(state, inputs)
            tt.received[state.tick, _j] = now()
            return out
        controller.step = timed
    return tt
