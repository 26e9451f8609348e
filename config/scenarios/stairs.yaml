# Climbing over stairs (Fig. 12): three 0.2 m steps of 1.0 m run, the first riser 1.5 m
# ahead of the head trunk's centre.  The top tread is 4 m long so that the whole body
# (about 3.3 m) can end up on it.
name: stairs
description: Three 0.2 m steps (1.0 m run) starting 1.5 m ahead; walk forward for 120 s.
duration_s: 120.0
terrain:
  type: stairs
  start_x_m: 1.5
  steps: 3
  rise_m: 0.2
  run_m: 1.0
  width_m: 4.0
  top_run_m: 4.0
commands:
  - {t: 0.0, command: forward}
