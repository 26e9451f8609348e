# Climbing three steps of 0.15 m and of 0.2 m (the shipped stairs): all N trunks must get
# above the top tread within 120 s without falling; 3 perturbed runs per rise.
# Cost: 2 cells x 3 runs x 120 s = 720 s simulated, about 4 min on 2 idle cores.
name: stairs
description: Three steps (1.0 m run) from 1.5 m ahead, rise 0.15 m and 0.2 m, 120 s; success = standing and all trunks on the top tread.
base: stairs
grid:
  terrain.rise_m: [0.15, 0.2]
repeats: 3
success:
  not_fallen: true
  all_on_top: true
metrics: [all_on_top_at_s, segments_on_top, forward_m, lateral_m]
capability:
  axis: terrain.rise_m
  label: step height [m]
