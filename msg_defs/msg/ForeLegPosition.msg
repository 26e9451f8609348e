# What leg i tells its rear leg i+1 on the same side after tick k (leg i -> leg i+1):
# the coordinate of the fore leg tip P_{i-1} and its propulsion distance Delta_{i-1} (section IV.A).
# Frame: C_i^s of the sending leg (the receiver transforms it with its own phi, psi, eq. (2)).
# Published on the leg's position topic with sim.fore_position: topic; by default
# (in_command) the same fields ride in the leg's LegCommand instead (LegCommand.msg).

std_msgs/Header header           # stamp: sim time of tick k; frame_id: the sender's leg frame
uint64 tick                      # control tick index k
uint8 segment                    # sender's segment index i
uint8 side                       # LegState.SIDE_LEFT or LegState.SIDE_RIGHT

uint8 mode                       # sender's control mode 1..4 after tick k
float64[3] tip_position          # [m] sender's tip in its C_i^s
float64[3] contact_point         # [m] sender's current contact point P_i in its C_i^s (the tip, in mode 4); NaN when not in stance
float64 propulsion_distance      # Delta_i [m] of eq. (5), inherited by the rear leg when it lands
float64 heading_reference        # psi* [rad] in odom: the first legs' desired heading (heading tracking); NaN from legs i > 1 or without it
float64 speed_propulsion_distance # the speed part of Delta_1 [m], relayed unchanged tail-wards (every-tick relay); NaN without it
