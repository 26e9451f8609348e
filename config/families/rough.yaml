# Rough ground under the whole run: a seeded heightfield 40 m x 12 m from 0.5 m ahead (a
# body that walks 15 m in 30 s, or drifts 5 m sideways, is still on it), amplitude 0.03,
# 0.05 or 0.08 m, control points 0.2 m or 0.5 m apart (the feature size); each cell pools
# the terrain seeds 1..20, one perturbed run each.  Success: standing and at least 3 m
# forward in 30 s.
# Cost: 6 cells x 20 runs x 30 s = 3600 s simulated; a heightfield run is about half as
# fast as a flat one, so about 60 min on 2 cores (`--cell terrain.feature_m=0.2` for half).
name: rough
description: Seeded heightfield 40 m x 12 m under the whole run, amplitude 0.03-0.08 m, features 0.2 or 0.5 m, seeds 1-20, 30 s; success = standing and >= 3 m forward.
base: rough
grid:
  terrain.amplitude_m: [0.03, 0.05, 0.08]
  terrain.feature_m: [0.2, 0.5]
ensemble:
  terrain.seed: {range: [1, 21]}
repeats: 1
success:
  not_fallen: true
  forward_m_min: 3.0
metrics: [forward_m, lateral_m, heading_change_deg]
capability:
  axis: terrain.amplitude_m
  label: rough amplitude [m]
  series: terrain.feature_m
  series_label: feature size [m]
