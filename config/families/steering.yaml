# Closed-loop steering on flat ground (docs/paper-notes.md, "Heading tracking"): four
# schedules of 35 s, 5 perturbed runs each.  The floors are criteria on every phase of a
# kind, in every cell:
#   forward after a turn (>= 5 s): |heading change| <= 15 deg, |heading - psi*| <= 5 deg from 5 s on;
#   left / right at the default rate for 20 s: heading change within +-25 % of psi*'s;
#   stop: no trunk moves > 0.3 m or turns > 5 deg, every trunk below 0.02 m/s within 3 s;
#   forward after stop walks again (>= 0.3 m in 3 s);
#   a turning Twist (5 s each of angular.z +-0.05, +-0.1, +-0.2 rad/s): mean yaw rate
#   within +-25 % of angular.z; a straight Twist (linear.x 0.1, 0.2, 0.3 m/s, 10-11 s each):
#   speed within +-30 % of linear.x (monotone: read phases[1..3].speed_mps).
# Cost: 4 cells x 5 runs x 35 s = 700 s simulated, about 4 min on 2 idle cores.
name: steering
description: Forward / left / right / stop schedules and Twist schedules on flat ground, 35 s; success = every steering floor.
base: flat
duration_s: 35
params:
  duration_s: 35
grid:
  commands:
    - [{t: 0.0, command: forward}, {t: 2.0, command: left}, {t: 22.0, command: forward},
       {t: 30.0, command: stop}]
    - [{t: 0.0, command: forward}, {t: 2.0, command: right}, {t: 22.0, command: stop},
       {t: 27.0, command: forward}]
    - [{t: 0.0, command: forward},
       {t: 2.0, twist: {linear_x: 0.3, angular_z: 0.05}}, {t: 7.0, twist: {linear_x: 0.3, angular_z: 0.1}},
       {t: 12.0, twist: {linear_x: 0.3, angular_z: 0.2}}, {t: 17.0, twist: {linear_x: 0.3, angular_z: 0.0}},
       {t: 19.0, twist: {linear_x: 0.3, angular_z: -0.05}}, {t: 24.0, twist: {linear_x: 0.3, angular_z: -0.1}},
       {t: 29.0, twist: {linear_x: 0.3, angular_z: -0.2}}]
    - [{t: 0.0, command: forward}, {t: 3.0, twist: {linear_x: 0.1, angular_z: 0.0}},
       {t: 14.0, twist: {linear_x: 0.2, angular_z: 0.0}}, {t: 25.0, twist: {linear_x: 0.3, angular_z: 0.0}}]
repeats: 5
success:
  not_fallen: true
  commands:
    - {command: forward, after: turn, min_duration_s: 5, abs_heading_change_deg_max: 15, heading_error_late_deg_max: 5}
    - {command: left, min_duration_s: 20, turn_ratio_min: 0.75, turn_ratio_max: 1.25}
    - {command: right, min_duration_s: 20, turn_ratio_min: 0.75, turn_ratio_max: 1.25}
    - {command: stop, stop_travel_m_max: 0.3, stop_turn_deg_max: 5.0, stop_rest_after_s_max: 3.0}
    - {command: forward, after: stop, min_duration_s: 3, forward_m_min: 0.3}
    - {command: twist_turn, min_duration_s: 5, turn_ratio_min: 0.75, turn_ratio_max: 1.25}
    - {command: twist_straight, min_duration_s: 10, speed_ratio_min: 0.7, speed_ratio_max: 1.3}
metrics: ["phases[1].turn_ratio", "phases[2].heading_change_deg", "phases[2].heading_error_late_max_deg",
          "phases[2].stop_travel_m", "phases[2].stop_turn_deg", "phases[3].stop_travel_m", "phases[3].stop_turn_deg",
          "phases[1].speed_mps", "phases[2].speed_mps", "phases[3].speed_mps", lateral_m]
