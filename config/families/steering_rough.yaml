# Closed-loop steering on the rough heightfield (+-0.05 m, seeds 1-5, 2 perturbed repeats
# each): forward, left 20 s, forward 8 s, stop 5 s; the floors of steering.yaml.
# Cost: 10 x 35 s = 350 s simulated; heightfield runs are about half as fast (7 min).
name: steering_rough
description: Forward / left / forward / stop / forward on the rough heightfield, 35 s; success = every steering floor.
base: rough
duration_s: 35
params:
  duration_s: 35
  terrain.size_m: [10.0, 10.0]
  terrain.start_x_m: 0.5
  commands:
    - {t: 0.0, command: forward}
    - {t: 2.0, command: left}
    - {t: 22.0, command: forward}
    - {t: 30.0, command: stop}
ensemble:
  terrain.seed: {range: [1, 6]}
repeats: 2
success:
  not_fallen: true
  commands:
    - {command: forward, after: turn, min_duration_s: 5, abs_heading_change_deg_max: 15, heading_error_late_deg_max: 5}
    - {command: left, min_duration_s: 20, turn_ratio_min: 0.75, turn_ratio_max: 1.25}
    - {command: stop, stop_travel_m_max: 0.3, stop_turn_deg_max: 5.0, stop_rest_after_s_max: 3.0}
metrics: ["phases[1].turn_ratio", "phases[2].heading_change_deg", "phases[2].heading_error_late_max_deg",
          "phases[3].stop_travel_m", "phases[3].stop_turn_deg", "phases[3].stop_rest_after_s"]
