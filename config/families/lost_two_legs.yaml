# Two legs lost for good at 5 s that are not neighbours (neither in line nor coupled),
# 5 pairs, 2 perturbed 30 s runs each (direct layout).  Success: standing and at least
# 40 % of the unfaulted 30 s walk (0.4 x 12.2 m, the flat family's median forward).
# Cost: 5 cells x 2 runs x 30 s = 300 s simulated, about 2 min on 2 cores.
name: lost_two_legs
description: Two non-adjacent legs lost for good at 5 s, flat 30 s; success = standing, >= 40 % of the unfaulted forward.
base: flat
duration_s: 30
grid:
  faults:
    - [{t: 5.0, fault: kill, node: L3, respawn: false}, {t: 5.0, fault: kill, node: L7, respawn: false}]
    - [{t: 5.0, fault: kill, node: R2, respawn: false}, {t: 5.0, fault: kill, node: R6, respawn: false}]
    - [{t: 5.0, fault: kill, node: L4, respawn: false}, {t: 5.0, fault: kill, node: R8, respawn: false}]
    - [{t: 5.0, fault: kill, node: L2, respawn: false}, {t: 5.0, fault: kill, node: R5, respawn: false}]
    - [{t: 5.0, fault: kill, node: R4, respawn: false}, {t: 5.0, fault: kill, node: L9, respawn: false}]
repeats: 2
success:
  not_fallen: true
  forward_m_min: 4.9     # 0.4 x 12.2 m
metrics: [forward_m, lateral_m, heading_change_deg]
