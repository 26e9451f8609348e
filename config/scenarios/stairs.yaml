# Climbing over stairs (Fig. 12): three 0.2 m steps of 1.0 m run, the first riser 1.5 m
# ahead of the head trunk's centre.  The top tread is 60 m long and the stairs 20 m wide:
# a body that has climbed keeps walking forward for the rest of the 120 s, and on smaller
# tops it walked off the far end or the side and fell (docs/paper-notes.md, "What was
# tried and taken back").
name: stairs
description: Three 0.2 m steps (1.0 m run) starting 1.5 m ahead; walk forward for 120 s.
duration_s: 120.0
terrain:
  type: stairs
  start_x_m: 1.5
  steps: 3
  rise_m: 0.2
  run_m: 1.0
  width_m: 20.0
  top_run_m: 60.0
commands:
  - {t: 0.0, command: forward}
