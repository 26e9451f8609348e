# The shipped turn schedule (forward 10 s, left 20 s, forward 10 s, right 20 s): each turn
# must turn the body by at least 30 deg its way, over 6 perturbed 60 s runs (one cell).
# Cost: 6 runs x 60 s = 360 s simulated, about 2 min on 2 idle cores.
name: turn
description: Forward, left, forward, right on flat ground (60 s); success = standing, >= +30 deg in the left phase, <= -30 deg in the right phase.
base: turn
repeats: 6
success:
  not_fallen: true
  phases:
    - {index: 1, heading_change_deg_min: 30.0}     # left
    - {index: 3, heading_change_deg_max: -30.0}    # right
metrics: ["phases[1].heading_change_deg", "phases[3].heading_change_deg", forward_m, lateral_m]
