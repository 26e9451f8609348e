# A single obstacle (Fig. 10): a 0.15 m high box across the path, 1.5 m ahead.
name: box
description: A 0.15 m high, 0.5 m deep, 2 m wide box 1.5 m ahead; walk forward for 60 s.
duration_s: 60.0
terrain:
  type: box
  size_m: [0.5, 2.0, 0.15]
  position_m: [1.75, 0.0]
commands:
  - {t: 0.0, command: forward}
