"""Tick timestamps for the benchmark: when the simulator published each leg's state and
when it received the matching command (``time.perf_counter_ns``, CLOCK_MONOTONIC, one
clock for every process of the machine).

Off the hot path: two preallocated int64 arrays (ticks x 2N), one store per message,
written to an ``.npz`` at the end of the run.  Used by the simulator node
(``fcp-sim --tick-times FILE``, ``fcp-launch --tick-times FILE``) and by the direct
layout, where "published" is the moment the states are read and "received" the moment
each controller's command exists.  No rclpy or pybullet here.
"""
from __future__ import annotations

from pathlib import Path
from time import perf_counter_ns

import numpy as np

__all__ = ["TickTimes", "load_latency", "latency_stats"]


class TickTimes:
    def __init__(self, ticks: int, legs: int, path: Path, layout: str):
        self.path, self.layout = Path(path), layout
        self.published = np.zeros((ticks, legs), dtype=np.int64)
        self.received = np.zeros((ticks, legs), dtype=np.int64)
        self.loop_start_ns = 0
        self.loop_end_ns = 0
        self.now = perf_counter_ns

    def write(self, ticks_done: int) -> None:
        self.loop_end_ns = self.loop_end_ns or perf_counter_ns()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(self.path, published=self.published[:ticks_done], received=self.received[:ticks_done],
                 loop_start_ns=self.loop_start_ns, loop_end_ns=self.loop_end_ns, layout=self.layout)


def latency_stats(published: np.ndarray, received: np.ndarray) -> dict:
    """Latency state -> command over every (tick, leg) with both stamps [ms]."""
    ok = (published > 0) & (received > 0)
    d = (received[ok] - published[ok]) / 1e6
    if d.size == 0:
        return {"p50": None, "p99": None, "max": None, "mean": None, "count": 0}
    return {"p50": round(float(np.percentile(d, 50)), 4), "p99": round(float(np.percentile(d, 99)), 4),
            "max": round(float(d.max()), 4), "mean": round(float(d.mean()), 4), "count": int(d.size)}


def load_latency(path: Path) -> dict | None:
    """{"latency_ms": ..., "loop_start_ns", "loop_end_ns"} of a tick-times file, or None."""
    path = Path(path)
    if not path.is_file():
        return None
    with np.load(path) as z:
        return {"latency_ms": latency_stats(z["published"], z["received"]),
                "loop_start_ns": int(z["loop_start_ns"]), "loop_end_ns": int(z["loop_end_ns"]),
                "ticks": int(z["published"].shape[0])}
