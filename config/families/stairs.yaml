# Climbing a flight of stairs: rise 0.10-0.25 m x run (tread) 0.6-1.2 m x 3 or 5 steps, the
# first riser 1.5 m ahead of the head trunk (the shipped stairs scenario is the cell
# rise 0.2 / run 1.0 / 3 steps).  Success: all N trunks above the top tread within 120 s,
# not fallen on the way; a run ends once every trunk is on top (end_when_met), so a
# climb costs its own length and a stall the full 120 s.
# 0.25 m is a step as high as the trunks: within reach of a tip (femur up to 2.8 rad).
# Cost: 32 cells x 2 runs x at most 120 s = at most 7680 s simulated; climbs end after
# 30-60 s, so about 40-60 min on 2 cores.
name: stairs
description: Stairs from 1.5 m ahead, rise 0.10-0.25 m, run 0.6-1.2 m, 3 or 5 steps, 120 s; success = standing and all trunks on the top tread.
base: stairs
duration_s: 120
grid:
  terrain.rise_m: [0.10, 0.15, 0.20, 0.25]
  terrain.run_m: [0.6, 0.8, 1.0, 1.2]
  terrain.steps: [3, 5]
repeats: 2
success:
  not_fallen: true
  all_on_top: true
  end_when_met: true
metrics: [all_on_top_at_s, segments_on_top, forward_m, lateral_m]
capability:
  axis: terrain.rise_m
  label: step height [m]
  series: terrain.run_m
  series_label: tread [m]
