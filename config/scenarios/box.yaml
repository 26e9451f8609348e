# A single obstacle (Fig. 10): a 0.15 m high box across the path, its near face 1.95 m
# ahead (the box family's cell 0.15 m high, 0.6 m deep, 2 m wide; config/families/box.yaml).
name: box
description: A 0.15 m high, 0.6 m deep, 2 m wide box 1.95 m ahead; walk forward for 60 s.
duration_s: 60.0
terrain:
  type: box
  size_m: [0.6, 2.0, 0.15]
  position_m: [2.25, 0.0]
commands:
  - {t: 0.0, command: forward}
