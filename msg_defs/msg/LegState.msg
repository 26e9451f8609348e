# State of one leg at control tick k, published by the simulator (simulator -> that leg's node).
#
# Frames: C_i^s is the leg frame of the paper's section II: origin at the start of Link 1,
# y outward, z down, x = y cross z (x points backward on left legs, forward on right legs).
# "odom" is the world-fixed frame of the simulation (z up); in a real robot it would be the
# segment's own odometry.  See docs/frames.md.

uint8 SIDE_LEFT=0
uint8 SIDE_RIGHT=1

std_msgs/Header header           # stamp: sim time of tick k; frame_id: the leg frame, e.g. "leg_L3"
uint64 tick                      # control tick index k (stamp = k * control period)
uint8 segment                    # segment index i, 1 = head (first), N = tail (end)
uint8 side                       # SIDE_LEFT or SIDE_RIGHT

float64[3] joint_angles          # theta_1..3 [rad]: motor angles (docs/kinematics.md)
float64[3] joint_velocities      # dtheta_1..3 [rad/s]
float64[3] tip_position          # [m] centre of the leg tip, in C_i^s
bool contact                     # true when the tip's normal force exceeds the configured threshold
float64 normal_force             # [N] sum of the normal forces on the tip (>= 0)

float64 intersegment_yaw         # phi_i [rad]: yaw of the joint to the fore trunk i-1 (eq. (3)); > 0 = fore trunk turned right. 0 for i = 1
float64 intersegment_pitch       # psi_i [rad]: pitch of that joint (eq. (3)); > 0 = fore trunk nose-down. 0 for i = 1

geometry_msgs/Pose trunk_pose    # [m], unit quaternion: pose of this leg's own trunk (frame B_i: x forward, y left, z up) in "odom"
float64[3] probe_depths          # [m] first legs only: z in C_i^s (down) of the terrain under the forward point of section V.A and two points beyond it (allocation.probe_points); NaN if no terrain is found or i > 1

# Messages on change (docs/graph.md, "Messages on change"), relayed by the simulator from the
# neighbours' LegCommands of tick k-1: the stamps of the messages this tick is computed from.
int64 rear_contact_tick          # tick of the rear leg's latest Contact (-1: none yet, the initial one)
int64 partner_in_mode_4_tick     # tick of the coupled leg's latest InMode4 (-1: none yet, the initial one)
