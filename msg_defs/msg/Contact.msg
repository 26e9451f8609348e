# The message "Contact" of section IV.A (leg i+1 -> leg i): "the leg tip contacted the ground".
# Published when contact_count changes (every tick with sim.lockstep_messages: every_tick or a
# fault plan; docs/graph.md, "Messages on change"); the event is a change of contact_count, so no landing is lost
# when the fore leg cannot act on it at once.

std_msgs/Header header           # stamp: sim time of tick k
uint64 tick                      # control tick index k
uint8 segment                    # sender's segment index (i+1)
uint8 side                       # LegState.SIDE_LEFT or LegState.SIDE_RIGHT
uint32 contact_count             # number of times the sender has landed on a new contact point (mode 3 -> 4)
