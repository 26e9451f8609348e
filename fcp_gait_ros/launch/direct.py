"""``--layout direct``: the simulator and the 2N controllers in this process, no ROS.

:func:`fcp_gait_ros.sim.run.run_scenario` with the launcher's options: exactly the tick
semantics of the ROS graph (a leg sees its neighbours' outputs of the previous tick and
the steering for the current one), so its ``trajectory_sha256`` equals the ROS
layouts'.  No rclpy is imported.
"""
from __future__ import annotations

from pathlib import Path

from fcp_gait_ros.sim.progress import Progress
from fcp_gait_ros.sim.run import run_scenario
from fcp_gait_ros.sim.ticktimes import TickTimes

__all__ = ["run_direct"]


def run_direct(cfg, scenario, ticks: int, *, run_dir: Path | None, summary_path: Path | None = None,
               progress: bool = True, realtime: bool = False, gui: bool = False,
               stop=None, stream=None, tick_times: Path | None = None,
               snapshot_times: list | None = None, animation_fps: float | None = None, plan=None) -> dict:
    """Run ``ticks`` control ticks; write summary.json/history.npz; return the summary.
    ``plan``: the faults to inject (default: the scenario's)."""
    bar = Progress(ticks * cfg.sim.control_dt_s, stream=stream) if progress else None
    hooks = [] if tick_times is None else [_instrument(ticks, tick_times)]
    result = run_scenario(cfg, scenario, ticks=ticks, hooks=hooks, progress=bar, stop=stop,
                          realtime=realtime, gui=gui, snapshot_times=snapshot_times,
                          run_dir=run_dir, summary_path=summary_path, animation_fps=animation_fps, plan=plan)
    return result.summary


def _instrument(ticks: int, path: Path):
    """Benchmark stamps of the direct layout: "published" when the tick's states are
    read, "received" when each controller's command exists (fcp_gait_ros.bench)."""
    def hook(run, loop):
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
        tt.loop_start_ns = now()

        def finish():
            tt.loop_end_ns = now()
            tt.write(run.tick)
        return finish
    return hook
