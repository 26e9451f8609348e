"""fcp-bench: real-time factor, tick latency, CPU time and memory of the three layouts
(docs/performance.md).  ``cli`` runs and reports, ``monitor`` samples a run's process
tree, ``ticktimes`` is the simulator's latency instrumentation, ``physics`` the
physics-only measurement."""
