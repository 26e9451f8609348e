"""Resource sampling of one run's process tree (psutil), from a thread of fcp-bench.

Every ``period_s`` it reads RSS and CPU time (user + system) of the launcher and all its
descendants (the tree is rescanned every ``rescan_s``; a process that exits keeps its
last CPU sample).  It keeps the peak of the summed RSS, the peak of the summed PSS
(proportional set size: shared library pages split among the processes that map them,
read less often, ``pss_period_s``, because smaps is slow to read) and a time series of
the total CPU time, from which :meth:`cpu_between` interpolates the CPU used by the run
between two ``perf_counter_ns`` instants (the tick loop's start and end).

The exact CPU time of a whole run comes from ``resource.getrusage(RUSAGE_CHILDREN)``
in fcp-bench (every process of a run is waited for by its parent); this sampler gives
the split start-up / tick loop and the memory.
"""
from __future__ import annotations

import threading
import time

import psutil

__all__ = ["TreeMonitor"]


class TreeMonitor:
    def __init__(self, pid: int, period_s: float = 0.1, rescan_s: float = 0.5, pss_period_s: float = 2.0):
        self.root = psutil.Process(pid)
        self.period_s, self.rescan_s, self.pss_period_s = period_s, rescan_s, pss_period_s
        self.procs: dict[int, psutil.Process] = {pid: self.root}
        self.cpu_last: dict[int, float] = {}
        self.samples: list[tuple[int, float]] = []          # (perf_counter_ns, total CPU s)
        self.peak_rss = 0
        self.peak_pss = 0
        self.peak_processes = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> TreeMonitor:
        self._thread = threading.Thread(target=self._loop, name="fcp-bench-monitor", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def _rescan(self) -> None:
        try:
            for child in self.root.children(recursive=True):
                self.procs.setdefault(child.pid, child)
        except psutil.Error:
            pass

    def _loop(self) -> None:
        last_scan = last_pss = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last_scan >= self.rescan_s:
                self._rescan()
                last_scan = now
            want_pss = now - last_pss >= self.pss_period_s
            rss = pss = alive = 0
            for pid, proc in list(self.procs.items()):
                try:
                    with proc.oneshot():
                        t = proc.cpu_times()
                        rss += proc.memory_info().rss
                        if want_pss:
                            pss += proc.memory_full_info().pss
                    self.cpu_last[pid] = t.user + t.system
                    alive += 1
                except psutil.Error:
                    self.procs.pop(pid, None)
            if want_pss:
                last_pss = now
                self.peak_pss = max(self.peak_pss, pss)
            self.peak_rss = max(self.peak_rss, rss)
            self.peak_processes = max(self.peak_processes, alive)
            self.samples.append((time.perf_counter_ns(), sum(self.cpu_last.values())))
            self._stop.wait(self.period_s)

    def cpu_between(self, t0_ns: int, t1_ns: int) -> float | None:
        """CPU seconds used by the tree between two perf_counter_ns instants (linear
        interpolation between samples); None without samples around both."""
        s = self.samples
        if len(s) < 2 or not (s[0][0] <= t0_ns < t1_ns <= s[-1][0]):
            return None
        return self._at(t1_ns) - self._at(t0_ns)

    def _at(self, t_ns: int) -> float:
        s = self.samples
        for (ta, ca), (tb, cb) in zip(s, s[1:]):
            if ta <= t_ns <= tb:
                return ca if tb == ta else ca + (cb - ca) * (t_ns - ta) / (tb - ta)
        return s[-1][1]
