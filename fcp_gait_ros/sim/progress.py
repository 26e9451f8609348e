"""The one progress line of a run: sim time, real-time factor and the head's distance.

Every program that runs a scenario prints it the same way (the direct loop, the
simulator node, the launcher's supervisor, resim, the report).  On a terminal the line
is rewritten in place about once a second; into a log or a pipe a full line is written
about every ten seconds.  Imports nothing of the simulator, so ROS-side programs can
use it without loading PyBullet.
"""
from __future__ import annotations

import math
import sys
import time
from typing import TextIO

__all__ = ["Progress", "TTY_PERIOD_S", "LOG_PERIOD_S"]

#: Seconds of wall time between updates on a terminal, and into a log or a pipe.
TTY_PERIOD_S, LOG_PERIOD_S = 1.0, 10.0


class Progress:
    """``[label]  sim t / T s   RTF r   distance d m`` on ``stream`` (default stderr)."""

    def __init__(self, total_s: float, *, label: str | None = None, stream: TextIO | None = None,
                 period_s: float | None = None):
        self.total_s = total_s
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period_s = period_s if period_s is not None else (TTY_PERIOD_S if self.tty else LOG_PERIOD_S)
        self.prefix = f"[{label}] " if label else ""
        self.start = time.perf_counter()
        self.last = -math.inf
        self._last_sim: float | None = None

    def restart(self) -> None:
        """Count wall time (for the RTF) from now, e.g. once the first tick runs."""
        self.start = time.perf_counter()

    def update(self, sim_time_s: float, distance_m: float | None = None, force: bool = False) -> None:
        """Print the line if ``period_s`` has passed since the last one (or ``force``:
        the final line, always ended by a newline, printed once per sim time)."""
        now = time.perf_counter()
        if force and self._last_sim == sim_time_s and self.last > -math.inf and not self.tty:
            return
        if not force and now - self.last < self.period_s:
            return
        self.last, self._last_sim = now, sim_time_s
        wall = now - self.start
        rtf = sim_time_s / wall if wall > 0 else 0.0
        text = f"  {self.prefix}sim {sim_time_s:7.2f} / {self.total_s:.1f} s   RTF {rtf:5.2f}"
        if distance_m is not None and math.isfinite(distance_m):
            text += f"   distance {distance_m:+6.2f} m"
        end = "\n" if (force or not self.tty) else "\r"
        self.stream.write(text + end)
        self.stream.flush()
