# Uneven terrain: a seeded heightfield within +-0.05 m, 40 m x 12 m from 0.5 m ahead of the
# head, so the whole run is on it (the rough family's cell 0.05 m / 0.2 m features, seed 4;
# config/families/rough.yaml).
name: rough
description: Seeded random heightfield (+-0.05 m, 40 m x 12 m) under the whole run; walk forward for 30 s.
duration_s: 30.0
terrain:
  type: heightfield
  start_x_m: 0.5
  size_m: [40.0, 12.0]
  resolution_m: 0.05
  feature_m: 0.2
  amplitude_m: 0.05
  seed: 4
commands:
  - {t: 0.0, command: forward}
