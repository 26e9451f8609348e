# Steering of the first legs (operator -> first legs): the contact-point allocation of
# section V.A and the propulsion distance Delta_1 of section V.B.  Published every tick.

uint8 COMMAND_STOP=0
uint8 COMMAND_FORWARD=1
uint8 COMMAND_LEFT=2
uint8 COMMAND_RIGHT=3

uint8 ALLOCATION_FORWARD=0       # new contact point on the target line, X_fr ahead (Fig. 9)
uint8 ALLOCATION_LEFT=1          # new contact points on the left side of the control areas (Fig. 9)
uint8 ALLOCATION_RIGHT=2         # new contact points on the right side

std_msgs/Header header           # stamp: sim time of the tick this command is for
uint64 tick                      # control tick index k this command is for (the operator answers /clock of tick k)
uint8 command                    # COMMAND_*: the operator's current command
uint8 allocation                 # ALLOCATION_*: where the first legs place P_new_1
float64 propulsion_distance_left # Delta_1 [m] of the left first leg
float64 propulsion_distance_right # Delta_1 [m] of the right first leg
uint32 sequence                  # increases by one with every change of command (word, speed or turn rate)
float64 turn_rate                # r* [rad/s] of the desired heading psi* (> 0: left); the first legs track psi* with Delta_1 (heading tracking)
