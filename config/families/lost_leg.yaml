# Walking on a lost leg (docs/graph.md, "Failure model"): one leg node killed for good at
# 5 s -- the simulator holds that leg lifted, its neighbours relay around it -- for each of
# the 20 legs, one perturbed 30 s run each (direct layout: it injects the same faults).
# Success: standing and at least 60 % of the unfaulted 30 s walk (forward_m_min below is
# 0.6 x 12.2 m, the median forward of the flat family, docs/results.md).
# Cost: 20 cells x 1 run x 30 s = 600 s simulated, about 3 min on 2 cores.
name: lost_leg
description: One leg lost for good at 5 s, each of the 20 legs, flat 30 s; success = standing, >= 60 % of the unfaulted forward.
base: flat
duration_s: 30
grid:
  faults:
    - [{t: 5.0, fault: kill, node: L1, respawn: false}]
    - [{t: 5.0, fault: kill, node: R1, respawn: false}]
    - [{t: 5.0, fault: kill, node: L2, respawn: false}]
    - [{t: 5.0, fault: kill, node: R2, respawn: false}]
    - [{t: 5.0, fault: kill, node: L3, respawn: false}]
    - [{t: 5.0, fault: kill, node: R3, respawn: false}]
    - [{t: 5.0, fault: kill, node: L4, respawn: false}]
    - [{t: 5.0, fault: kill, node: R4, respawn: false}]
    - [{t: 5.0, fault: kill, node: L5, respawn: false}]
    - [{t: 5.0, fault: kill, node: R5, respawn: false}]
    - [{t: 5.0, fault: kill, node: L6, respawn: false}]
    - [{t: 5.0, fault: kill, node: R6, respawn: false}]
    - [{t: 5.0, fault: kill, node: L7, respawn: false}]
    - [{t: 5.0, fault: kill, node: R7, respawn: false}]
    - [{t: 5.0, fault: kill, node: L8, respawn: false}]
    - [{t: 5.0, fault: kill, node: R8, respawn: false}]
    - [{t: 5.0, fault: kill, node: L9, respawn: false}]
    - [{t: 5.0, fault: kill, node: R9, respawn: false}]
    - [{t: 5.0, fault: kill, node: L10, respawn: false}]
    - [{t: 5.0, fault: kill, node: R10, respawn: false}]
repeats: 1
success:
  not_fallen: true
  forward_m_min: 7.3     # 0.6 x 12.2 m
metrics: [forward_m, lateral_m, heading_change_deg]
