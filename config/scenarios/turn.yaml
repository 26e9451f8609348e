# Operation performance (Fig. 11): forward, turn left, forward, turn right.
name: turn
description: Forward 10 s, left 20 s, forward 10 s, right 20 s on flat ground.
duration_s: 60.0
terrain:
  type: flat
commands:
  - {t: 0.0, command: forward}
  - {t: 10.0, command: left}
  - {t: 30.0, command: forward}
  - {t: 40.0, command: right}
