# Command of one leg for control tick k (leg node -> simulator), the answer to LegState of tick k.
# Frames: C_i^s as in LegState.msg.

std_msgs/Header header           # stamp: the stamp of the LegState this command answers; frame_id: the leg frame
uint64 tick                      # control tick index k of that LegState
uint8 segment                    # segment index i, 1 = head
uint8 side                       # LegState.SIDE_LEFT or LegState.SIDE_RIGHT

float64[3] desired_joint_angles  # theta_hat_1..3 [rad]: the set point of the PD law of eq. (1)
float64[3] desired_tip_position  # [m] the desired tip position in C_i^s those angles reach (P_up, P_new_i or P_hat_i)
uint8 mode                       # control mode 1..4 of section III after this tick's transition
bool ik_clamped                  # true when the desired tip was out of reach and was clamped

# Messages on change (docs/graph.md, "Messages on change"): the stamps of this leg's latest
# Contact and InMode4 up to this tick; the simulator relays them in the neighbours' next LegStates.
int64 contact_tick               # tick of this leg's latest Contact (-1: none sent yet)
int64 in_mode_4_tick             # tick of this leg's latest InMode4 (-1: none sent yet)

# What this leg tells its rear leg after tick k: the content of ForeLegPosition.msg (its
# mode is the one above). With sim.fore_position: in_command (the default) the rear leg
# reads it here, and no ForeLegPosition is published (docs/graph.md, "Messages on change").
float64[3] tip_position          # [m] this leg's tip in its C_i^s (its LegState's of tick k)
float64[3] contact_point         # [m] its contact point P_i in C_i^s (the tip, in mode 4); NaN when not in stance
float64 propulsion_distance      # Delta_i [m] of eq. (5)
float64 heading_reference        # psi* [rad] in odom: the first legs' desired heading; NaN from legs i > 1 or without it
float64 speed_propulsion_distance # the speed part of Delta_1 [m], relayed tail-wards; NaN without it

# The damping of eq. (1) on this leg's three motors from this tick on: K_d [N m s/rad];
# NaN: the simulator's gait.kd. A leg at rest asks for gait.kd_at_rest (docs/paper-notes.md, "Stop").
float64 kd
