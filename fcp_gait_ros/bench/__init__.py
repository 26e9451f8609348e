"""fcp-bench: real-time factor, tick latency, CPU time and memory of the three layouts
(docs/performance.md).  ``cli`` runs and reports, ``monitor`` samples a run's process
tree, ``tickprofile`` profiles a direct-layout tick, ``physics`` is the physics-only
measurement; the simulator's latency stamps are :mod:`fcp_gait_ros.sim.ticktimes`."""
