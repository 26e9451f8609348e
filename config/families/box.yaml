# Over a box across the path: height 0.08-0.20 m x depth (along the path) 0.3-1.0 m, the
# widths 1, 2 and 3 m pooled into every cell; its centre 2.25 m ahead, so its near face is
# 1.75-2.1 m ahead of the head trunk (the shipped box scenario is the cell 0.15 m / 0.6 m,
# 2 m wide).  Success: all N trunks beyond the box's far face within 60 s, not fallen on
# the way over and down; a run ends once they are.
# Cost: 12 cells x 3 widths x 1 run x at most 60 s; crossings end after 15-30 s, so about
# 15 min on 2 cores.
name: box
description: A box 1.75-2.1 m ahead, 0.08-0.20 m high, 0.3-1.0 m deep, 1-3 m wide, 60 s; success = standing and all trunks past it.
base: box
duration_s: 60
grid:
  terrain.size_m[2]: [0.08, 0.12, 0.15, 0.20]
  terrain.size_m[0]: [0.3, 0.6, 1.0]
ensemble:
  terrain.size_m[1]: [1.0, 2.0, 3.0]
repeats: 1
success:
  not_fallen: true
  all_past: true
  end_when_met: true
metrics: [all_past_at_s, segments_past, forward_m, lateral_m, heading_change_deg]
capability:
  axis: terrain.size_m[2]
  label: box height [m]
  series: terrain.size_m[0]
  series_label: depth [m]
