# The fault floors of the processes layout (docs/graph.md, "Failure model"), as an
# ensemble: every run is `fcp-launch --layout processes` (23 processes: the simulator, the
# operator, 20 leg nodes and the launcher), flat ground, 30 s, perturbation seed 1.
# * 10 kill cells: kill -9 of one leg node at a planned tick, restarted, rejoining 0.5 s
#   (sim) later -- first, middle and rear legs of both sides, at times from 4 to 25 s;
# * 3 stop cells: SIGSTOP of a leg node, SIGCONT 3 s (sim) later;
# * one unfaulted cell (faults: []), the reference of the forward floor.
# Each run is also run in the direct layout (compare_direct): the floor "reproducible
# from the fault entry" is the criterion equal_to_direct.
# Success: standing, forward >= 10.4 m (0.85 x 12.2 m, the median forward of the flat
# family, docs/results.md; `python -m fcp_gait_ros.campaign.floors` also gives the ratio
# to the unfaulted run of the same seed), the trajectory of direct, and every killed leg
# back in the lockstep within 2 s of wall time (faults[0].wall_out_s: from the states of
# its first tick out to its command of the rejoin tick; the stop cells have no kill).
# The wall-clock deadlines are those of the tests' lockstep runs (10 s; test/rosproc.py
# LOCKSTEP_ARGS): a deadline missed while 23 processes start on 2 cores would make a
# run differ from direct for a reason that is not its fault; planned outages are never
# waited for, so the deadlines do not touch the faults measured here.
# Cost: 14 runs x 30 s at RTF ~0.3 plus ~15 s start-up each, and 14 direct runs of 30 s:
# about 30 min on 2 cores (run it alone: `fcp-campaign faults_processes --dry-run`).
name: faults_processes
description: Processes layout, flat 30 s; kill -9 of one leg node (respawned) in 10 cells, SIGSTOP 3 s in 3, one unfaulted reference; success = standing, >= 10.4 m (85 %), the direct layout's trajectory, the killed leg back within 2 s wall.
base: flat
duration_s: 30
layout: processes
compare_direct: true
params:
  sim.command_deadline_s: 10.0
  sim.neighbour_deadline_s: 10.0
grid:
  faults:
    - []
    - [{t: 4.13, fault: kill, node: L1}]
    - [{t: 6.58, fault: kill, node: R1}]
    - [{t: 9.02, fault: kill, node: L2}]
    - [{t: 11.47, fault: kill, node: R4}]
    - [{t: 13.91, fault: kill, node: L5}]
    - [{t: 16.36, fault: kill, node: R6}]
    - [{t: 18.8, fault: kill, node: L7}]
    - [{t: 21.25, fault: kill, node: R8}]
    - [{t: 23.69, fault: kill, node: L10}]
    - [{t: 25.0, fault: kill, node: R10}]
    - [{t: 7.5, fault: stop, node: R3, duration_s: 3.0}]
    - [{t: 14.5, fault: stop, node: L6, duration_s: 3.0}]
    - [{t: 21.5, fault: stop, node: R9, duration_s: 3.0}]
repeats: 1
success:
  not_fallen: true
  forward_m_min: 10.4     # 0.85 x 12.2 m
  equal_to_direct: true
  rejoin_wall_s_max: 2.0
metrics: [forward_m, lateral_m, "faults[0].wall_out_s", "faults[0].missed_ticks", "restarts[0].announced_after_s",
          rejoin_wait_s, deadline_misses, rtf]
