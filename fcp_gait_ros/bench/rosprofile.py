"""Where a single-process tick goes, without a profiler: wall clocks around its parts.

    python -m fcp_gait_ros.bench.rosprofile [--duration 10] [--segments 10] [--scenario flat]
                                        [--json FILE]

Runs ``fcp-launch --layout single-process`` in this process with a timer around each
part of a tick, and prints ms per tick of every part's own time (its wall time less that
of the timed parts it called):

* the work the direct layout does too: ``SimulationRun.advance`` (physics, eq. (1)'s
  torques, the run metrics), ``SimulationRun.leg_states`` and the 2N
  ``LegController.step``;
* the ROS layer: ``Publisher.publish`` (rclpy, rmw and Fast DDS, which in one process
  also hands the message to its readers), the executor (``spin_once`` less the
  callbacks it ran: Fast DDS's take, rclpy's dispatch, and the callbacks not timed
  here, e.g. timers), and the Python of the legs' callbacks (``LegNode._offer``: decode,
  check, the tick join, encode), of the simulator's (its command callbacks and the start
  of a tick) and of the operator's and the launcher's ``/clock`` callbacks.

The share of the direct work in the whole estimates the single-process / direct RTF
ratio (direct's own loop costs a little on top).  The wall time inside ``spin_once``
is also set against the main thread's CPU time there: on a VM the difference is mostly
time the hypervisor gave to others (steal in /proc/stat), since in one process every
message is delivered in the publisher's call.

Why not cProfile: it adds overhead to every Python call (x1.4 of a single-process tick,
docs/speed.md), most to the many small calls of the ROS layer; these timers wrap about
300 calls per tick at N = 10 and cost ~1 us each, counted in the parts they wrap.
docs/speed.md quotes its output.  Measurement only: the wrappers are removed afterwards.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

from fcp_gait_ros.core import controller
from fcp_gait_ros.launch import cli as launch_cli
from fcp_gait_ros.launch import supervisor
from fcp_gait_ros.ros import leg_node, operator_node, sim_node
from fcp_gait_ros.sim import run as sim_run

__all__ = ["PARTS", "DIRECT_PARTS", "profile_single_process", "main"]

#: part -> what it is (the order of the printout)
PARTS = {
    "advance": "SimulationRun.advance: physics, eq. (1), metrics",
    "leg_states": "SimulationRun.leg_states",
    "controllers": "2N LegController.step",
    "publish": "Publisher.publish (rclpy + Fast DDS, in-process delivery)",
    "executor": "executor: spin_once less the timed callbacks",
    "legs_python": "legs' callbacks (LegNode._offer) less the above",
    "sim_python": "simulator's command callbacks and tick start less the above",
    "clock_callbacks": "operator's and launcher's /clock callbacks",
}
#: the parts the direct layout does too
DIRECT_PARTS = ("advance", "leg_states", "controllers")


class _Clock:
    """Own wall time per part: a stack of running timers, each charged its elapsed time
    less that of the timers started inside it.  Only the tick loop counts: from the first
    tick's start to the simulator's ``finish`` (itself not counted), so the start-up and
    the end of the run are not in the figures."""

    def __init__(self):
        self.own = dict.fromkeys((*PARTS, "finish"), 0.0)
        self.calls = dict.fromkeys((*PARTS, "finish"), 0)
        self._stack: list[list] = []             # [start, time of the timed calls inside, counted]
        self.active = False
        self.spin_wall = self.spin_cpu = 0.0
        self.spins = 0

    def wrap(self, part: str, fn, before=None):
        own, calls, stack = self.own, self.calls, self._stack

        def timed(*args, **kwargs):
            if before is not None:
                before()
            frame = [time.perf_counter(), 0.0, self.active]
            stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                stack.pop()
                elapsed = time.perf_counter() - frame[0]
                if frame[2]:
                    own[part] += elapsed - frame[1]
                    calls[part] += 1
                if stack:
                    stack[-1][1] += elapsed
        return timed

    def start(self) -> None:
        self.active = True

    def stop(self) -> None:
        self.active = False


class _TimedExecutor:
    """The launcher's executor with its ``spin_once`` timed (the rest passed through)."""

    def __init__(self, executor, clock: _Clock):
        self._executor, self._clock = executor, clock
        self._spin = clock.wrap("executor", executor.spin_once)

    def __getattr__(self, name):
        return getattr(self._executor, name)

    def spin_once(self, timeout_sec=None):
        clock, counted = self._clock, self._clock.active
        c0, t0 = time.thread_time(), time.perf_counter()
        try:
            return self._spin(timeout_sec=timeout_sec)
        finally:
            if counted:
                clock.spin_wall += time.perf_counter() - t0
                clock.spin_cpu += time.thread_time() - c0
                clock.spins += 1


@contextlib.contextmanager
def _timers(clock: _Clock):
    from rclpy.publisher import Publisher  # rclpy only for this ROS measurement
    patches = [(sim_run.SimulationRun, "advance", "advance", {}),
               (sim_run.SimulationRun, "leg_states", "leg_states", {}),
               (controller.LegController, "step", "controllers", {}),
               (Publisher, "publish", "publish", {}),
               (leg_node.LegNode, "_offer", "legs_python", {}),
               (sim_node.SimNode, "_begin_tick", "sim_python", {"before": clock.start}),
               (sim_node.SimNode, "finish", "finish", {"before": clock.stop}),
               (operator_node.OperatorNode, "_on_clock", "clock_callbacks", {}),
               (supervisor.Supervisor, "_on_clock", "clock_callbacks", {})]
    saved = [(owner, name, owner.__dict__[name]) for owner, name, _part, _hooks in patches]
    saved.append((sim_node.SimNode, "_command_cb", sim_node.SimNode.__dict__["_command_cb"]))
    saved.append((launch_cli, "make_executor", launch_cli.make_executor))
    for owner, name, part, hooks in patches:
        setattr(owner, name, clock.wrap(part, getattr(owner, name), **hooks))
    command_cb, make_executor = sim_node.SimNode._command_cb, launch_cli.make_executor
    sim_node.SimNode._command_cb = lambda self, j: clock.wrap("sim_python", command_cb(self, j))
    launch_cli.make_executor = lambda *a, **kw: _TimedExecutor(make_executor(*a, **kw), clock)
    try:
        yield
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)


def profile_single_process(duration_s: float = 10.0, segments: int = 10, scenario: str = "flat") -> dict:
    """One single-process run of ``duration_s`` with the timers; ms per tick of each part."""
    clock = _Clock()
    argv = ["--layout", "single-process", "--scenario", scenario, "--duration", str(duration_s),
            "--param", f"robot.segments:={segments}", "--quiet"]
    with _timers(clock):
        code = launch_cli.main(argv)
    if code != 0:
        raise RuntimeError(f"fcp-launch {' '.join(argv)} exited {code}")
    ticks = clock.calls["advance"]              # one advance per tick
    if ticks == 0:
        raise RuntimeError("the run advanced no tick")
    per_tick = {p: round(1e3 * clock.own[p] / ticks, 3) for p in PARTS}
    total = sum(clock.own[p] for p in PARTS)
    direct = sum(clock.own[p] for p in DIRECT_PARTS)
    return {"segments": segments, "scenario": scenario, "duration_s": duration_s, "ticks": ticks,
            "ms_per_tick": per_tick, "calls_per_tick": {p: round(clock.calls[p] / ticks, 2) for p in PARTS},
            "total_ms_per_tick": round(1e3 * total / ticks, 3),
            "ros_ms_per_tick": round(1e3 * (total - direct) / ticks, 3),
            "direct_share": round(direct / total, 3) if total else None,
            "spin_once_calls_per_tick": round(clock.spins / ticks, 2),
            "spin_wall_minus_cpu_ms_per_tick": round(1e3 * (clock.spin_wall - clock.spin_cpu) / ticks, 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=10.0, help="sim time of the run [s]")
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--scenario", default="flat")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures here")
    a = ap.parse_args(argv)
    try:
        r = profile_single_process(a.duration, a.segments, a.scenario)
    except RuntimeError as exc:
        print(f"rosprofile: {exc}", file=sys.stderr)
        return 1
    print(f"single-process layout, N = {r['segments']}, scenario {r['scenario']}, {r['ticks']} ticks: "
          f"{r['total_ms_per_tick']:.3f} ms per tick in the tick loop")
    print(f"{'part':64s} {'ms/tick':>8s} {'calls/tick':>10s}")
    for p, what in PARTS.items():
        mark = "  (direct too)" if p in DIRECT_PARTS else ""
        print(f"{what + mark:64s} {r['ms_per_tick'][p]:8.3f} {r['calls_per_tick'][p]:10.2f}")
    print(f"ROS layer: {r['ros_ms_per_tick']:.3f} ms per tick; the direct work is {r['direct_share']:.3f} "
          f"of the tick (about the single-process / direct RTF ratio)")
    print(f"spin_once: {r['spin_once_calls_per_tick']:.1f} calls per tick; wall less the main thread's CPU "
          f"{r['spin_wall_minus_cpu_ms_per_tick']:.3f} ms per tick (waits, or steal on a VM)")
    if a.json is not None:
        a.json.write_text(json.dumps(r, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
