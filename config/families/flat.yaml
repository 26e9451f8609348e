# Walk straight on flat ground: the floors of the straight walk as a success rate over
# 10 perturbed 30 s runs (one cell).
# Cost: 10 runs x 30 s = 300 s simulated, about 1.5 min on 2 idle cores (--repeats 20 for a tighter interval).
name: flat
description: Walk forward on flat ground for 30 s; success = standing, >= 3 m forward, |lateral| <= 0.5 m.
base: flat
repeats: 10
success:
  not_fallen: true
  forward_m_min: 3.0
  abs_lateral_m_max: 0.5
metrics: [forward_m, lateral_m, heading_change_deg, relay_error_m.p95, steps_per_leg.min,
          coupled_swing_violations]
