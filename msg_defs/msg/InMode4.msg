# The message "In Mode 4" of section IV.A, between the two legs the automaton couples
# (the left and right legs of one segment, docs/paper-notes.md).  Published when in_mode_4 or
# ready_to_leave changes (every tick with sim.lockstep_messages: every_tick or a fault plan;
# docs/graph.md, "Messages on change").

std_msgs/Header header           # stamp: sim time of tick k
uint64 tick                      # control tick index k
uint8 segment                    # sender's segment index i
uint8 side                       # sender's side, LegState.SIDE_LEFT or LegState.SIDE_RIGHT
bool in_mode_4                   # sender is in mode 4 (stance) after tick k
bool ready_to_leave              # sender is in mode 4 and may leave it at tick k+1 (announce step of the handshake)
