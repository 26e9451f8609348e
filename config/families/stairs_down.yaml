# Walking down a flight of stairs: the robot starts on a landing 3 or 5 steps high whose
# edge (the first step down) is 1.5 m ahead of the head trunk; rise 0.10-0.20 m x run
# 0.6-1.2 m.  Success: all N trunks beyond the last riser within 60 s, not fallen on the
# way; a run ends once they are (end_when_met).
# Cost: 24 cells x 1 run x at most 60 s; a descent ends after 10-25 s, so about 10 min on
# 2 cores.
name: stairs_down
description: Down a flight of stairs from a landing, rise 0.10-0.20 m, run 0.6-1.2 m, 3 or 5 steps, 60 s; success = standing and all trunks past the last riser.
base: stairs
duration_s: 60
params:
  terrain.descending: true
grid:
  terrain.rise_m: [0.10, 0.15, 0.20]
  terrain.run_m: [0.6, 0.8, 1.0, 1.2]
  terrain.steps: [3, 5]
repeats: 1
success:
  not_fallen: true
  all_past: true
  end_when_met: true
metrics: [all_past_at_s, segments_past, forward_m, lateral_m]
capability:
  axis: terrain.rise_m
  label: step height, down [m]
  series: terrain.run_m
  series_label: tread [m]
