# A drop off a ledge, the way down of a box: the robot starts on a landing 0.08-0.20 m
# high (the box family's heights) whose edge is 1.5 m ahead (a descending staircase of one
# step).  Success: all N trunks down beyond the edge within 30 s, not fallen on the way; a
# run ends once they are.
# Cost: 4 cells x 3 runs x at most 30 s; about 3 min on 2 cores.
name: drop
description: Off a ledge 0.08-0.20 m high 1.5 m ahead, 30 s; success = standing and all trunks down beyond the edge.
base: stairs
duration_s: 30
params:
  terrain.descending: true
  terrain.steps: 1
grid:
  terrain.rise_m: [0.08, 0.12, 0.15, 0.20]
repeats: 3
success:
  not_fallen: true
  all_past: true
  end_when_met: true
metrics: [all_past_at_s, segments_past, forward_m, lateral_m]
capability:
  axis: terrain.rise_m
  label: ledge height [m]
