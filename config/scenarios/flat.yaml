# Walk straight ahead on flat ground (section VI.B, "walk straight").
name: flat
description: Walk forward on flat asphalt for 30 s.
duration_s: 30.0
terrain:
  type: flat
commands:
  - {t: 0.0, command: forward}
