# Seeded rough ground within +-0.03 m and +-0.05 m (the shipped amplitude): each cell pools
# the heightfield seeds 1..5, each with 2 perturbed repeats (10 runs per cell).
# Cost: 2 cells x 10 runs x 30 s = 600 s simulated; a heightfield run is about half as fast
# as a flat one, so about 6 min on 2 cores.
name: rough
description: Seeded random heightfield ahead, amplitude 0.03 m or 0.05 m, seeds 1-5, 30 s; success = standing and >= 2 m forward.
base: rough
grid:
  terrain.amplitude_m: [0.03, 0.05]
ensemble:
  terrain.seed: {range: [1, 6]}
repeats: 2
success:
  not_fallen: true
  forward_m_min: 2.0
metrics: [forward_m, lateral_m, heading_change_deg]
capability:
  axis: terrain.amplitude_m
  label: rough amplitude [m]
