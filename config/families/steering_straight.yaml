# The straight-walk floor of closed-loop steering: 60 s forward on flat ground, 6
# perturbed runs; every run must end within 0.3 m of its start line and 5 deg of its
# start heading.  Cost: 6 x 60 s = 360 s simulated, about 2 min on 2 idle cores.
name: steering_straight
description: Forward 60 s on flat ground; success = standing, |lateral| <= 0.3 m and |heading| <= 5 deg at the end.
base: flat
duration_s: 60
repeats: 6
success:
  not_fallen: true
  abs_lateral_m_max: 0.3
  abs_heading_change_deg_max: 5.0
metrics: [forward_m, lateral_m, heading_change_deg]
