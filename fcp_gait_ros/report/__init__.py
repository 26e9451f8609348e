"""Figures and results of runs: ``fcp-report`` (docs/results.md).

* :mod:`fcp_gait_ros.report.data` -- :class:`RunData`, read from a run folder
  (``summary.json`` + ``history.npz`` of :class:`fcp_gait_ros.sim.run.SimulationRun`) or
  reconstructed from an MCAP bag of the graph;
* :mod:`fcp_gait_ros.report.figures` -- the figures (pure matplotlib, Agg): first legs'
  contact points (Fig. 11 analogue), gait diagram, trunk paths, snapshot strip;
* :mod:`fcp_gait_ros.report.snapshots` -- PyBullet headless renders at chosen sim times
  (Fig. 12 analogue);
* :mod:`fcp_gait_ros.report.results` -- runs every shipped scenario and writes
  ``docs/results.md``;
* :mod:`fcp_gait_ros.report.cli` -- ``fcp-report`` (also ``python -m fcp_gait_ros.report``).

Importing this package imports neither rclpy nor pybullet.
"""
from fcp_gait_ros.report.errors import ReportError

__all__ = ["ReportError"]
