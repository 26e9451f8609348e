"""Campaigns: perturbed ensembles of runs and their success rates (docs/campaigns.md).

The walking body is chaotic (a last-bit difference grows into a different run), so a
result is a success rate over perturbed repeats, never one trajectory.

* :mod:`fcp_gait_ros.campaign.family` -- the family file schema (pydantic) and its errors;
* :mod:`fcp_gait_ros.campaign.plan` -- every (cell, repeat) as a validated run specification;
* :mod:`fcp_gait_ros.campaign.runner` -- running them (this process, a local process pool,
  or a Dask cluster) into the resumable results file;
* :mod:`fcp_gait_ros.campaign.launcher` -- a ROS layout's runs: each through ``fcp-launch``
  as a child process, one at a time (and compared with direct);
* :mod:`fcp_gait_ros.campaign.results` -- the results file ``runs.jsonl``;
* :mod:`fcp_gait_ros.campaign.stats` -- success criteria, Wilson intervals, the per-cell aggregate;
* :mod:`fcp_gait_ros.campaign.outputs` -- cells.json, cells.md, success.png;
* :mod:`fcp_gait_ros.campaign.floors` -- the fault floors (docs/graph.md) from fault campaigns;
* :mod:`fcp_gait_ros.campaign.cli` -- ``fcp-campaign`` (also ``python -m fcp_gait_ros.campaign``).

Above ``sim`` (runs go through :func:`fcp_gait_ros.sim.run.run_scenario`, or the
``fcp-launch`` command line), below ``report``.
Importing this package imports none of its modules.
"""
