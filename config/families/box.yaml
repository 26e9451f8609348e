# Walking over a 0.5 m deep box across the path, 0.10 m and 0.15 m high (the shipped box),
# 3 perturbed 60 s runs per height.  The summary has no per-trunk end positions, so
# "the whole body got over the box" is read from the head: 5.2 m forward puts a straight
# body of 10 trunks (9 x 0.35 m behind the head) past the box's far edge at 2.0 m.
# Cost: 2 cells x 3 runs x 60 s = 360 s simulated, about 2 min on 2 idle cores.
name: box
description: A 0.5 m deep, 2 m wide box 1.5 m ahead, 0.10 m or 0.15 m high, 60 s; success = standing and the head 5.2 m forward.
base: box
grid:
  terrain.size_m[2]: [0.10, 0.15]
repeats: 3
success:
  not_fallen: true
  forward_m_min: 5.2
metrics: [forward_m, lateral_m, heading_change_deg]
capability:
  axis: terrain.size_m[2]
  label: box height [m]
