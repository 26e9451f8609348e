# Uneven terrain: a seeded heightfield within +-0.05 m, starting 0.5 m ahead of the head.
name: rough
description: Seeded random heightfield (+-0.05 m) ahead of the robot; walk forward for 30 s.
duration_s: 30.0
terrain:
  type: heightfield
  start_x_m: 0.5
  size_m: [8.0, 4.0]
  resolution_m: 0.05
  feature_m: 0.2
  amplitude_m: 0.05
  seed: 4
commands:
  - {t: 0.0, command: forward}
